// Loss of vision: hold when the marker is lost, retract when the tissue track stays bad, resume.
#include <catch2/catch.hpp>

#include "ts/control/vision_supervisor.hpp"

using namespace ts;
using control::VisionMode;

namespace {
Pose at(double x) { return make_pose(Mat3::Identity(), Vec3(x, 0.0, 0.05)); }
constexpr std::int64_t kMs = 1'000'000;
}  // namespace

TEST_CASE("A lost marker holds the last safe goal after 120 ms and resumes when found", "[control][vision]") {
  control::VisionSupervisor v;
  std::int64_t t = 0;
  for (int k = 0; k < 10; ++k, t += 40 * kMs) {
    CHECK(v.update(t, true, true, at(0.001 * k)).translation().x() == Approx(0.001 * k));
  }
  // Marker gone: the goal keeps following the servo for 120 ms (no hold yet), then holds.
  CHECK(v.update(t, false, true, at(0.02)).translation().x() == Approx(0.02));
  CHECK(v.mode() == VisionMode::tracking);
  t += 200 * kMs;
  const Pose g = v.update(t, false, true, at(0.05));
  CHECK(v.mode() == VisionMode::holding);
  CHECK(g.translation().x() == Approx(0.02));  // the last goal commanded while all was good
  t += 5000 * kMs;                             // holding for as long as the tissue is fine: no retreat
  CHECK(v.update(t, false, true, at(0.05)).translation().x() == Approx(0.02));
  CHECK(v.mode() == VisionMode::holding);
  CHECK(v.update(t + kMs, true, true, at(0.03)).translation().x() == Approx(0.03));
  CHECK(v.mode() == VisionMode::tracking);
}

TEST_CASE("A bad tissue track holds at once, then retracts along the probe axis after 1 s", "[control][vision]") {
  control::VisionSupervisor v;
  std::int64_t t = 0;
  (void)v.update(t, true, true, at(0.01));
  t += 10 * kMs;
  Pose g = v.update(t, true, false, at(0.02));
  CHECK(v.mode() == VisionMode::holding);
  CHECK(g.translation().x() == Approx(0.01));
  t += 999 * kMs;
  g = v.update(t, true, false, at(0.02));
  CHECK(v.mode() == VisionMode::holding);
  t += 1 * kMs;
  g = v.update(t, true, false, at(0.02));
  CHECK(v.mode() == VisionMode::retracting);
  CHECK(g.translation().z() == Approx(0.05));  // retreat starts from the held goal
  t += 1000 * kMs;                             // 5 mm/s for 1 s: 5 mm along -z of the tip frame
  g = v.update(t, true, false, at(0.02));
  CHECK(g.translation().z() == Approx(0.045));
  CHECK(g.translation().x() == Approx(0.01));
  t += 10'000 * kMs;  // never more than 10 mm
  g = v.update(t, true, false, at(0.02));
  CHECK(g.translation().z() == Approx(0.040));
  // Both good again: tracking resumes.
  g = v.update(t + kMs, true, true, at(0.02));
  CHECK(v.mode() == VisionMode::tracking);
  CHECK(g.translation().x() == Approx(0.02));
  CHECK(std::string(control::to_string(VisionMode::retracting)) == "retracting");
}
