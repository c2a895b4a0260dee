#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "ts/hal/mock/actuator_plant.hpp"

using ts::hal::mock::ActuatorPlant;
using ts::hal::mock::classic_psm_actuators;

TEST_CASE("A current step accelerates the joint by gear * Kt * I / J", "[hal][mock][plant]") {
  ActuatorPlant p(6, 7, 1);
  p.set_position(0, 0.0);
  const auto& yaw = classic_psm_actuators()[0];
  p.drive(6, 0, {true, 0.5});
  p.advance(5'000'000);  // 5 ms: current loop settled (0.2 ms), friction small against the drive
  const double effort = yaw.drive_direction * yaw.torque_constant * 0.5 * yaw.gear_ratio;
  const double accel = (std::abs(effort) - yaw.coulomb) / yaw.inertia;  // viscous negligible at these speeds
  CHECK(std::abs(p.velocity(0)) == Approx(accel * 0.005).epsilon(0.05));
  CHECK(std::signbit(p.velocity(0)) == std::signbit(effort));
  // Amplifier off: friction brings it to rest.
  p.drive(6, 0, {false, 0.0});
  p.advance(2'000'000'000);
  CHECK(p.velocity(0) == 0.0);
}

TEST_CASE("Encoder and pot agree with the joint position through the dVRK scale factors", "[hal][mock][plant]") {
  ActuatorPlant p(6, 7, 3);
  for (int a = 0; a < 7; ++a) {
    const auto& s = classic_psm_actuators()[static_cast<std::size_t>(a)];
    const double q = 0.5 * (s.q_min + s.q_max) + 0.3 * (s.q_max - s.q_min);
    p.set_position(a, q);
    p.advance(1'000'000);
    const std::uint8_t board = a < 4 ? 6 : 7;
    const int axis = a < 4 ? a : a - 4;
    const auto m = p.sense(board, axis);
    const double bits_to_position = s.drive_direction * 2.0 * std::numbers::pi / (s.counts_per_turn * s.gear_ratio);
    INFO(s.name);
    CHECK(static_cast<double>(m.encoder_counts) * bits_to_position == Approx(q).margin(std::abs(bits_to_position)));
    const double q_pot = s.pot_offset + m.pot_V * s.pot_scale;
    CHECK(q_pot == Approx(q).margin(std::abs(s.pot_scale) * 5e-3));  // 1 mV noise, 5 sigma
    CHECK(m.pot_V > 0.0);
    CHECK(m.pot_V < 4.5);
  }
  CHECK(p.actuator_of(7, 3) == -1);
  CHECK(p.sense(7, 3).encoder_counts == 0);
}

TEST_CASE("Hard stops hold the joint at its limits", "[hal][mock][plant]") {
  ActuatorPlant p;
  p.drive(6, 2, {true, 3.0});  // insertion pushed out
  p.advance(3'000'000'000);
  CHECK(p.position(2) == Approx(classic_psm_actuators()[2].q_max));
  CHECK(p.velocity(2) == 0.0);
}

TEST_CASE("The same seed gives the same sensor noise", "[hal][mock][plant]") {
  ActuatorPlant a(6, 7, 42), b(6, 7, 42), c(6, 7, 43);
  for (auto* p : {&a, &b, &c}) {
    p->drive(6, 1, {true, 0.2});
    p->advance(10'000'000);
  }
  CHECK(a.sense(6, 1).pot_V == b.sense(6, 1).pot_V);
  CHECK(a.sense(6, 1).current_A == b.sense(6, 1).current_A);
  CHECK(a.sense(6, 1).pot_V != c.sense(6, 1).pot_V);
}
