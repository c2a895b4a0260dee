#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "ts/io/errors.hpp"
#include "ts/io/hand_eye_file.hpp"
#include "ts/io/probe_file.hpp"

using namespace ts;

TEST_CASE("hand-eye file: written and read back exactly; bad fields are named", "[io][hand_eye]") {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string path = (dir / "ts_hand_eye.yaml").string();
  io::HandEyeFile f;
  f.C_T_B = make_pose(Vec3(1, 2, 3), 0.7, Vec3(0.01, -0.02, 0.15));
  f.E_T_M = make_pose(Vec3(0, 1, 0), -0.3, Vec3(0.004, 0.0, -0.01));
  f.poses = 15;
  f.rms_rotation_deg = 0.12;
  f.source = "mock";
  io::write_hand_eye_file(path, f);
  const auto g = io::read_hand_eye_file(path);
  CHECK((g.C_T_B.matrix() - f.C_T_B.matrix()).norm() < 1e-12);
  CHECK((g.E_T_M.matrix() - f.E_T_M.matrix()).norm() < 1e-12);
  CHECK(g.poses == 15);
  CHECK(g.source == "mock");
  CHECK_FALSE(g.created.empty());
  CHECK_THROWS_WITH(io::read_hand_eye_file((dir / "ts_no_such.yaml").string()), Catch::Contains("cannot open"));
  const std::string bad = (dir / "ts_hand_eye_bad.yaml").string();
  std::ofstream(bad)
      << "%YAML:1.0\n---\nC_T_B: !!opencv-matrix\n   rows: 4\n   cols: 4\n   dt: d\n   data: [ 2., 0., 0., 0., "
         "0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1. ]\n";
  CHECK_THROWS_WITH(io::read_hand_eye_file(bad), Catch::Contains("'C_T_B' is not a rigid transform"));
  CHECK_THROWS_AS(io::write_hand_eye_file("/nonexistent/dir/x.yaml", f), io::InputError);
}

TEST_CASE("hand-eye file: the kinematic corrections round-trip; older files read as none; implausible ones refused",
          "[io][hand_eye]") {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string path = (dir / "ts_hand_eye_kin.yaml").string();
  io::HandEyeFile f;
  f.method = "shah+kinematic";
  f.joint_offsets = {0.0, -0.003, 0.0008, 0.006, -0.005, 0.0};
  f.wrist_link_m = 1e-4;
  io::write_hand_eye_file(path, f);
  const auto g = io::read_hand_eye_file(path);
  CHECK(g.method == "shah+kinematic");
  CHECK(g.joint_offsets == f.joint_offsets);
  CHECK(g.wrist_link_m == f.wrist_link_m);
  CHECK(g.shaft_length_m == 0.0);

  const std::string identity =
      "!!opencv-matrix\n   rows: 4\n   cols: 4\n   dt: d\n   data: [ 1., 0., 0., 0., 0., 1., "
      "0., 0., 0., 0., 1., 0., 0., 0., 0., 1. ]\n";
  const std::string old = (dir / "ts_hand_eye_old.yaml").string();
  std::ofstream(old) << "%YAML:1.0\n---\nC_T_B: " << identity << "E_T_M: " << identity << "method: shah\n";
  const auto h = io::read_hand_eye_file(old);
  CHECK(h.joint_offsets == std::array<double, 6>{});
  const std::string degrees = (dir / "ts_hand_eye_deg.yaml").string();
  std::ofstream(degrees) << "%YAML:1.0\n---\nC_T_B: " << identity << "E_T_M: " << identity
                         << "joint_offsets: !!opencv-matrix\n   rows: 1\n   cols: 6\n   dt: d\n   data: [ 0., 0.3, 0., "
                            "0.4, 0., 0. ]\n";
  CHECK_THROWS_WITH(io::read_hand_eye_file(degrees), Catch::Contains("'joint_offsets' entry 1"));
}

TEST_CASE("probe file: written and read back; missing name, millimetres and bad sources are named", "[io][probe]") {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string path = (dir / "ts_probe.yaml").string();
  io::ProbeFile f;
  f.name = "KeyDot plate probe";
  f.M_T_P = make_pose(Vec3(1, 0, 0), 3.14159, Vec3(0.01625, 0.0025, -0.010));
  f.array_length_mm = 40.0;
  f.contact_source = "pivot";
  f.pivot_poses = 20;
  f.pivot_rms_mm = 0.12;
  io::write_probe_file(path, f);
  const auto g = io::read_probe_file(path);
  CHECK(g.name == f.name);
  CHECK((g.M_T_P.matrix() - f.M_T_P.matrix()).norm() < 1e-12);
  CHECK(g.array_length_mm == 40.0);
  CHECK(g.contact_source == "pivot");
  CHECK(g.pivot_poses == 20);
  CHECK_FALSE(g.created.empty());

  auto write = [&](const std::string& name, const std::string& body) {
    std::string p = (dir / name).string();
    std::ofstream(p) << "%YAML:1.0\n---\n" << body;
    return p;
  };
  const std::string mm =
      "M_T_P: !!opencv-matrix\n   rows: 4\n   cols: 4\n   dt: d\n   data: [ 1., 0., 0., 16.25, 0., 1., "
      "0., 2.5, 0., 0., 1., -10., 0., 0., 0., 1. ]\n";
  const std::string ok =
      "M_T_P: !!opencv-matrix\n   rows: 4\n   cols: 4\n   dt: d\n   data: [ 1., 0., 0., 0.016, 0., 1., "
      "0., 0.0025, 0., 0., 1., -0.01, 0., 0., 0., 1. ]\n";
  CHECK_THROWS_WITH(io::read_probe_file(write("ts_probe_noname.yaml", ok)), Catch::Contains("field 'name'"));
  CHECK_THROWS_WITH(io::read_probe_file(write("ts_probe_mm.yaml", "name: p\n" + mm)),
                    Catch::Contains("millimetres given?"));
  CHECK_THROWS_WITH(io::read_probe_file(write("ts_probe_src.yaml", "name: p\ncontact_source: guess\n" + ok)),
                    Catch::Contains("'contact_source' is 'guess'"));
  CHECK_THROWS_WITH(io::read_probe_file(write("ts_probe_nomat.yaml", "name: p\n")),
                    Catch::Contains("'M_T_P' is missing"));
  CHECK(io::read_probe_file(write("ts_probe_min.yaml", "name: p\n" + ok)).contact_source == "nominal");
}
