// The dVRK joint PID on the Classic PSM actuator plant: a held pose stays, a step settles, faults
// stop the output.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

#include "ts/control/joint_pid.hpp"
#include "ts/core/rates.hpp"
#include "ts/hal/mock/actuator_plant.hpp"

using namespace ts;

TEST_CASE("The PID law: proportional, derivative, clamp, tracking error, non-finite input", "[control][pid]") {
  control::JointPid<1> pid({control::PidGains{10.0, 2.0, 0.0, 0.5, 3.0}});
  std::array<double, 1> u{};
  REQUIRE(pid.step({0.1}, nullptr, {0.0}, {0.5}, u).is_ok());
  CHECK(u[0] == Approx(10.0 * 0.1 - 2.0 * 0.5));
  REQUIRE(pid.step({0.45}, nullptr, {0.0}, {0.0}, u).is_ok());
  CHECK(u[0] == Approx(3.0));  // clamped
  const Status s = pid.step({0.6}, nullptr, {0.0}, {0.0}, u);
  CHECK(s.code() == StatusCode::deactivate);
  CHECK_THAT(std::string(s.reason()), Catch::Contains("tracking error"));
  CHECK(u[0] == 0.0);
  CHECK(pid.step({std::numeric_limits<double>::quiet_NaN()}, nullptr, {0.0}, {0.0}, u).code() ==
        StatusCode::deactivate);
}

TEST_CASE("The PSM gains hold the actuator plant and settle a step on the insertion joint", "[control][pid]") {
  hal::mock::ActuatorPlant plant(6, 7, 1);
  plant.set_position(2, 0.08);
  control::JointPid<7> pid(control::classic_psm_gains());
  std::array<double, 7> q{}, qd{}, effort{};
  hal::mock::read_joints(plant, q, qd);
  std::array<double, 7> goal = q;
  goal[2] += 0.005;  // a 5 mm insertion step
  const std::int64_t dt = rates::kServo.period_ns;
  double peak = 0.0, settled_at = -1.0;
  for (int k = 0; k < 1500; ++k) {  // 1 s at 1.5 kHz
    hal::mock::read_joints(plant, q, qd);
    REQUIRE(pid.step(goal, nullptr, q, qd, effort).is_ok());
    hal::mock::drive_efforts(plant, effort);
    plant.advance(dt);
    const double x = q[2] - (goal[2] - 0.005);
    peak = std::max(peak, x);
    if (std::abs(q[2] - goal[2]) < 0.00025 && settled_at < 0.0) {
      settled_at = k * 1.0 / 1500.0;
    } else if (std::abs(q[2] - goal[2]) >= 0.00025) {
      settled_at = -1.0;
    }
  }
  INFO("settled at " << settled_at << " s, peak " << peak * 1e3 << " mm");
  CHECK(settled_at >= 0.0);
  CHECK(settled_at < 0.2);
  CHECK(peak < 0.0055);  // under 10 % overshoot
  for (int i = 0; i < 7; ++i) {
    if (i != 2) {
      CHECK(std::abs(q[static_cast<std::size_t>(i)] - goal[static_cast<std::size_t>(i)]) < 0.01);
    }
  }
}
