// PsmPlant: the bench PSM's model errors shift forward kinematics by the seeded amounts, the wrist
// has its backlash, and the coupling and placement round-trip.
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>

#include "ts/hal/mock/psm_plant.hpp"

namespace {

using namespace ts;
using hal::mock::PsmArmModel;
using hal::mock::PsmJoints;
using hal::mock::PsmModelErrors;
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kHalfPi = std::numbers::pi / 2.0;

// The Classic PSM with a large-needle-driver wrist (dvrk_protocol.md section 7), as a test fixture.
PsmArmModel classic_psm() {
  PsmArmModel m;
  m.rows = {{{kHalfPi, 0.0, 0.0, kHalfPi, false, -1.588, 1.588},
             {-kHalfPi, 0.0, 0.0, -kHalfPi, false, -0.925, 0.925},
             {kHalfPi, 0.0, 0.0, -0.4318, true, 0.0, 0.24},
             {0.0, 0.0, 0.4162, 0.0, false, -4.538, 4.538},
             {-kHalfPi, 0.0, 0.0, -kHalfPi, false, -1.396, 1.396},
             {-kHalfPi, 0.0091, 0.0, -kHalfPi, false, -1.396, 1.396}}};
  m.tooltip_rotation << 0, -1, 0, 0, 0, 1, -1, 0, 0;
  m.actuator_to_joint << -1.5632, 0, 0, 0, 0, 1.0186, 0, 0, 0, -0.8306, 0.6089, 0.6089, 0, 0, -1.2177, 1.2177;
  return m;
}

const PsmJoints kPose{0.1, -0.15, 0.12, 0.3, 0.2, -0.1};

}  // namespace

TEST_CASE("PsmPlant: seeded model errors are in their bounds, the same for a seed, different across seeds",
          "[hal][mock][psm_plant]") {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const PsmModelErrors e = hal::mock::seeded_model_errors(seed);
    for (std::size_t i = 0; i < 6; ++i) {
      CHECK(std::abs(e.joint_offset[i]) <= (i == 2 ? 1e-3 : 0.5 * kDeg));
    }
    CHECK(std::abs(e.shaft_length_m) <= 0.3e-3);
    CHECK(std::abs(e.wrist_link_m) <= 0.1e-3);
    CHECK(e.wrist_backlash_rad >= 0.2 * kDeg);
    CHECK(e.wrist_backlash_rad <= 0.4 * kDeg);
    CHECK(hal::mock::seeded_model_errors(seed).joint_offset == e.joint_offset);
  }
  CHECK(hal::mock::seeded_model_errors(1).joint_offset != hal::mock::seeded_model_errors(2).joint_offset);
}

TEST_CASE("PsmPlant: each model error shifts forward kinematics by its seeded amount", "[hal][mock][psm_plant]") {
  const PsmArmModel m = classic_psm();
  const hal::mock::PsmTrueArm nominal(m, {});
  SECTION("a joint offset is that joint turned (or inserted) further") {
    for (std::size_t j = 0; j < 6; ++j) {
      PsmModelErrors e;
      e.joint_offset[j] = j == 2 ? 0.8e-3 : 0.4 * kDeg;
      PsmJoints q = kPose;
      q[j] += e.joint_offset[j];
      const Pose expected = nominal.forward(q);
      const Pose got = hal::mock::PsmTrueArm(m, e).forward(kPose);
      CHECK((got.translation() - expected.translation()).norm() < 1e-12);
      CHECK((got.linear() - expected.linear()).norm() < 1e-12);
      const Pose before = nominal.forward(kPose);  // and it is an error: the pose differs
      CHECK((got.translation() - before.translation()).norm() + (got.linear() - before.linear()).norm() > 1e-5);
    }
  }
  SECTION("insertion offset: the tip moves by it along the shaft") {
    PsmModelErrors e;
    e.joint_offset[2] = 0.9e-3;
    const Pose a = nominal.forward(kPose), b = hal::mock::PsmTrueArm(m, e).forward(kPose);
    CHECK((b.translation() - a.translation()).norm() == Approx(0.9e-3).epsilon(1e-9));
  }
  SECTION("shaft length: the tip moves by it along the shaft, the orientation stays") {
    PsmModelErrors e;
    e.shaft_length_m = 0.25e-3;
    const Pose a = nominal.forward(kPose), b = hal::mock::PsmTrueArm(m, e).forward(kPose);
    CHECK((b.translation() - a.translation()).norm() == Approx(0.25e-3).epsilon(1e-9));
    CHECK((b.linear() - a.linear()).norm() < 1e-12);
  }
  SECTION("wrist link: the tip moves by it, orientation unchanged") {
    PsmModelErrors e;
    e.wrist_link_m = 0.08e-3;
    const Pose a = nominal.forward(kPose), b = hal::mock::PsmTrueArm(m, e).forward(kPose);
    CHECK((b.translation() - a.translation()).norm() == Approx(0.08e-3).epsilon(1e-9));
    CHECK((b.linear() - a.linear()).norm() < 1e-12);
  }
}

TEST_CASE("PsmPlant: placement through the coupling, and wrist backlash on a reversal", "[hal][mock][psm_plant]") {
  PsmModelErrors e;
  e.wrist_backlash_rad = 0.3 * kDeg;
  hal::mock::PsmPlant plant(classic_psm(), e, 1);
  plant.place(kPose, 0.1);
  for (std::size_t i = 0; i < 6; ++i) {
    CHECK(plant.coupled_joints()[i] == Approx(kPose[i]).margin(1e-12));
    CHECK(plant.joints()[i] == Approx(kPose[i]).margin(1e-12));
  }
  // Turn disc 2 (wrist pitch = 1.0186 disc 2) forward by 1 deg of wrist, then back by 0.2 deg: the
  // joint follows a half-play behind on the way out and does not move on the small reversal.
  const double d0 = plant.actuators().position(4);
  plant.actuators().set_position(4, d0 + 1.0 * kDeg / 1.0186);
  plant.advance(1000);
  CHECK(plant.joints()[4] == Approx(kPose[4] + 1.0 * kDeg - 0.15 * kDeg).margin(1e-9));
  plant.actuators().set_position(4, d0 + 0.8 * kDeg / 1.0186);
  plant.advance(1000);
  CHECK(plant.joints()[4] == Approx(kPose[4] + 0.85 * kDeg).margin(1e-9));  // inside the play: still
  plant.actuators().set_position(4, d0);
  plant.advance(1000);
  CHECK(plant.joints()[4] == Approx(kPose[4] + 0.15 * kDeg).margin(1e-9));  // the other side of the play
  // The shoulder joints have no backlash.
  CHECK(plant.joints()[0] == Approx(plant.coupled_joints()[0]).margin(1e-15));
  // The true tip is the true arm at the joints as they are.
  const Pose tip = plant.true_tip();
  CHECK((tip.translation() - plant.arm().forward(plant.joints()).translation()).norm() < 1e-15);
}
