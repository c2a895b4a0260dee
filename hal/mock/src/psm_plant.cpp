#include "ts/hal/mock/psm_plant.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "ts/core/splitmix.hpp"

namespace ts::hal::mock {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

}  // namespace

PsmModelErrors seeded_model_errors(std::uint64_t seed) noexcept {
  SplitMix64 rng(seed * 0x2545F4914F6CDD1DULL + 7);
  PsmModelErrors e;
  for (std::size_t i = 0; i < e.joint_offset.size(); ++i) {
    e.joint_offset[i] = i == 2 ? 1e-3 * rng.symmetric() : 0.5 * kDeg * rng.symmetric();
  }
  e.shaft_length_m = 0.3e-3 * rng.symmetric();
  e.wrist_link_m = 0.1e-3 * rng.symmetric();
  e.wrist_backlash_rad = (0.3 + 0.1 * rng.symmetric()) * kDeg;
  return e;
}

PsmTrueArm::PsmTrueArm(const PsmArmModel& model, const PsmModelErrors& errors)
    : model_(model), true_rows_(model.rows), errors_(errors) {
  for (std::size_t i = 0; i < true_rows_.size(); ++i) {
    true_rows_[i].offset += errors.joint_offset[i];
  }
  true_rows_[3].d += errors.shaft_length_m;
  true_rows_[5].a += errors.wrist_link_m;
}

Pose PsmTrueArm::forward(const PsmJoints& q) const noexcept {
  Pose P;
  P.matrix() = kernels::geometry::dh_chain(true_rows_.data(), q.data(), 6);
  P.linear() = P.linear() * model_.tooltip_rotation;
  return P;
}

PsmPlant::PsmPlant(const PsmArmModel& model, const PsmModelErrors& errors, std::uint64_t seed, std::uint8_t board_a,
                   std::uint8_t board_b)
    : actuators_(board_a, board_b, seed), arm_(model, errors), seed_(seed) {
  joints_ = coupled_joints();
}

std::size_t PsmPlant::sim_truth(std::span<double> out) const noexcept {
  if (out.size() < kSimTruthValues) {
    return 0;
  }
  const Pose tip = true_tip();
  std::size_t k = 0;
  out[k++] = static_cast<double>(seed_);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      out[k++] = tip.linear()(r, c);
    }
  }
  for (int r = 0; r < 3; ++r) {
    out[k++] = tip.translation()[r];
  }
  for (const double q : joints_) {
    out[k++] = q;
  }
  out[k++] = jaw();
  out[k++] = grip_;
  return k;
}

bool PsmPlant::sim_place(std::span<const double> values) noexcept {
  if (values.size() != kSimPlaceValues ||
      !std::all_of(values.begin(), values.begin() + 7, [](double v) { return std::isfinite(v); })) {
    return false;
  }
  PsmJoints q{};
  std::copy_n(values.begin(), 6, q.begin());
  place(q, values[6]);
  if (std::isfinite(values[7])) {
    grasp(values[7]);
  } else {
    grasp_ = false;
  }
  return true;
}

PsmJoints PsmPlant::coupled_joints() const noexcept {
  Eigen::Vector4d discs;
  for (int i = 0; i < 4; ++i) {
    discs[i] = actuators_.position(3 + i);
  }
  const Eigen::Vector4d wrist = arm_.model().actuator_to_joint * discs;
  return {actuators_.position(0), actuators_.position(1), actuators_.position(2), wrist[0], wrist[1], wrist[2]};
}

void PsmPlant::follow_backlash() noexcept {
  const PsmJoints in = coupled_joints();
  const double half = 0.5 * arm_.errors().wrist_backlash_rad;
  for (std::size_t i = 0; i < 3; ++i) {
    joints_[i] = in[i];
  }
  for (std::size_t i = 3; i < 6; ++i) {  // the cable drive takes up its play before the joint moves
    joints_[i] = std::clamp(joints_[i], in[i] - half, in[i] + half);
  }
}

double PsmPlant::jaw() const noexcept {
  const Eigen::RowVector4d row = arm_.model().actuator_to_joint.row(3);
  double j = 0.0;
  for (int i = 0; i < 4; ++i) {
    j += row[i] * actuators_.position(3 + i);
  }
  return j;
}

void PsmPlant::advance(std::int64_t dt_ns) noexcept {
  // The grip on the probe is a stiff spring evaluated once per step. A step of one servo period
  // (667 us, how the servo drives the plant) is taken whole, so the simulation at the servo rate is
  // unchanged; a longer one (an emulator or a real-time scan catching up after its host stalled)
  // would hold the first force for all of it and pump the wrist up to tens of rad/s, so it is taken
  // in 50 us pieces. Only the last piece draws sensor noise (nothing reads the others'): the draws
  // were about two thirds of a piece's cost (ASan build: a 10 ms step 0.14 -> 0.05 ms).
  constexpr std::int64_t kWhole_ns = 666'667, kPiece_ns = 50'000;
  if (dt_ns <= kWhole_ns) {
    advance_step(dt_ns, true);
    return;
  }
  for (; dt_ns > kPiece_ns; dt_ns -= kPiece_ns) {
    advance_step(kPiece_ns, false);
  }
  advance_step(dt_ns, true);
}

void PsmPlant::advance_step(std::int64_t dt_ns, bool draw_noise) noexcept {
  if (grasp_) {
    // The squeeze on the probe as a jaw effort, onto the discs through the coupling's transpose
    // (power: tau_discs . qd_discs = tau_jaw . qd_jaw).
    const Eigen::RowVector4d row = arm_.model().actuator_to_joint.row(3);
    double jaw_v = 0.0;
    for (int i = 0; i < 4; ++i) {
      jaw_v += row[i] * actuators_.velocity(3 + i);
    }
    const double overlap = grasp_contact_ - jaw();
    grip_ = overlap > 0.0 ? std::max(0.0, grasp_k_ * overlap - grasp_c_ * jaw_v) : 0.0;
    for (int i = 0; i < 4; ++i) {
      actuators_.set_external_effort(3 + i, row[i] * grip_);
    }
  }
  if (draw_noise) {
    actuators_.advance(dt_ns);
  } else {
    actuators_.advance_physics(dt_ns);
  }
  follow_backlash();
}

void PsmPlant::place(const PsmJoints& q, double jaw) noexcept {
  const Eigen::Vector4d wrist(q[3], q[4], q[5], jaw);
  const Eigen::Vector4d discs = arm_.model().actuator_to_joint.inverse() * wrist;
  for (int i = 0; i < 3; ++i) {
    actuators_.set_position(i, q[static_cast<std::size_t>(i)]);
  }
  for (int i = 0; i < 4; ++i) {
    actuators_.set_position(3 + i, discs[i]);
  }
  joints_ = coupled_joints();
}

}  // namespace ts::hal::mock
