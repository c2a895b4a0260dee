// dVRK tool JSON files: both DH layouts, comments, pi/2 snapping, and a clear error for each kind
// of bad file.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>

#include "temp_file.hpp"
#include "ts/io/dvrk_tool.hpp"
#include "ts/io/errors.hpp"

namespace {

using namespace ts;
const std::string kTool = std::string(TS_TEST_DATA_DIR) + "/dvrk/CADIERE_FORCEPS_400049.json";

using test::temp_file;

/// The fixture with one substitution.
std::string variant(const std::string& from, const std::string& to) {
  std::string s = io::read_text_file(kTool);
  const auto at = s.find(from);
  REQUIRE(at != std::string::npos);
  return s.replace(at, from.size(), to);
}

}  // namespace

TEST_CASE("dVRK tool: the Cadiere forceps file", "[io][dvrk_tool]") {
  const io::DvrkToolFile t = io::read_dvrk_tool(kTool);
  CHECK(t.name == "CADIERE_FORCEPS_400049");
  CHECK(t.rows[0].d == 0.4162);
  CHECK(t.rows[1].alpha == -std::numbers::pi / 2);  // 1.5708 snapped, as the dVRK does
  CHECK(t.rows[1].offset == -std::numbers::pi / 2);
  CHECK(t.rows[2].a == 0.0091);
  CHECK(t.rows[0].q_max == Approx(4.53786));
  CHECK_FALSE(t.rows[2].prismatic);
  CHECK(t.jaw_min == Approx(-0.349066));
  CHECK(t.actuator_to_joint(0, 0) == -1.5632);
  CHECK(t.actuator_to_joint(3, 3) == 1.2177);
  CHECK(t.tooltip_offset(2, 0) == -1.0);
  REQUIRE(t.has_engage);
  CHECK(t.engage_upper[1] == Approx(0.174533));
}

TEST_CASE("dVRK tool: the older \"links\" layout reads the same", "[io][dvrk_tool]") {
  std::string s = variant("\"convention\": \"modified\",\n        \"joints\"", "\"links\"");
  for (std::size_t at = 0; (at = s.find("\"name\":", at)) != std::string::npos;) {
    s.replace(at, 7, "\"convention\": \"modified\", \"name\":");
    at += 30;
  }
  const io::DvrkToolFile a = io::read_dvrk_tool(kTool), b = io::read_dvrk_tool(temp_file("ts_tool_links.json", s));
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(a.rows[i].alpha == b.rows[i].alpha);
    CHECK(a.rows[i].d == b.rows[i].d);
    CHECK(a.rows[i].offset == b.rows[i].offset);
  }
}

TEST_CASE("dVRK tool: bad files are refused naming the file and the field", "[io][dvrk_tool]") {
  const auto refused = [](const std::string& text, const std::string& what) {
    const std::string path = temp_file("ts_tool_bad.json", text);
    try {
      (void)io::read_dvrk_tool(path);
      FAIL("accepted: " << what);
    } catch (const io::InputError& e) {
      CHECK_THAT(e.what(), Catch::Contains("ts_tool_bad.json") && Catch::Contains(what));
    }
  };
  refused("{ not json", "not a dVRK tool JSON file");
  refused(variant("\"convention\": \"modified\",\n        \"joints\"", "\"convention\": \"standard\",\n \"joints\""),
          "convention 'standard'");
  refused(variant("\"D\": 0.4162", "\"D\": \"long\""), "DH row 1: \"D\" is missing or not a number");
  refused(variant("\"ActuatorToJointPosition\"", "\"JointToActuatorPosition\""), "ActuatorToJointPosition");
  refused(variant("[-1.5632, 0.0, 0.0, 0.0]", "[0.0, 0.0, 0.0, 0.0]"), "singular");
  refused(variant("[0.0, -1.0, 0.0, 0.0],", "[0.0, -2.0, 0.0, 0.0],"), "not a rigid transform");
  refused(variant("\"jaw\"", "\"claw\""), "\"jaw\" is missing");
  refused(variant("\"lower\": [-4.53786, -0.174533", "\"lower\": [-4.53786, 0.3"),
          "\"tool-engage-position\": entry 2 has lower 0.300000 above upper 0.174533");
  CHECK_THROWS_AS(io::read_dvrk_tool("/nonexistent/tool.json"), io::InputError);
}

TEST_CASE("dVRK PSM arm kinematics: the Classic PSM file, and bad rows", "[io][dvrk_tool]") {
  const std::string path = std::string(TS_TEST_DATA_DIR) + "/dvrk/PSM-classic.json";
  const io::DvrkArmFile a = io::read_dvrk_psm_kinematics(path);
  CHECK(a.name == "PSM-classic");
  CHECK(a.rows[0].alpha == std::numbers::pi / 2);  // 1.5708 snapped
  CHECK(a.rows[0].offset == std::numbers::pi / 2);
  CHECK_FALSE(a.rows[1].prismatic);
  CHECK(a.rows[2].prismatic);
  CHECK(a.rows[2].offset == -0.4318);  // not snapped: a length
  CHECK(a.rows[2].q_max == 0.240);
  std::string s = io::read_text_file(path);
  s.replace(s.find("\"prismatic\""), 11, "\"revolute\"");
  CHECK_THROWS_WITH(
      io::read_dvrk_psm_kinematics(temp_file("ts_psm_rev.json", s)),
      Catch::Contains("DH row 3: type 'revolute': this row is prismatic (outer yaw, outer pitch, insertion)"));
  CHECK_THROWS_WITH(io::read_dvrk_psm_kinematics(kTool),
                    Catch::Contains("DH row 3: type 'revolute': this row is prismatic"));
}
