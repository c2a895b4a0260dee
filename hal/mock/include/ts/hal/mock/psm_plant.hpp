// PsmPlant: the bench world's Classic PSM. The seven geared actuators (ActuatorPlant: motor
// currents -> efforts through Kt and the gear ratios, inertia, viscous and Coulomb friction, hard
// stops, quantised encoders, noisy pots, current feedback) behind the board-level plant interface,
// plus the arm they move: the tool's actuator-to-joint coupling, cable backlash on the wrist, and
// the kinematic chain with seeded model errors the controller is not told (joint offsets, an
// insertion offset, shaft and wrist link length errors). Without them the controller's nominal
// kinematics would be exact and visual servoing would have nothing to correct.
//
// The chain is described by its parameters (PsmArmModel: the modified-DH rows, the tooltip
// rotation, the coupling), given by whoever builds the bench (the apps pass the controller's
// nominal PSM model; hal/mock does not see control). The DH arithmetic is the kernels' one
// (ts/kernels/geometry/modified_dh.hpp), shared with the controller.
//
// Frames and units: B = the PSM base (the remote centre of motion), the tip frame after the tooltip
// rotation; radians and metres. Joints: outer yaw, outer pitch, insertion, roll, wrist pitch, wrist
// yaw (+ jaw). The classic PSM is counterbalanced mechanically: gravity is not modelled.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "ts/core/pose.hpp"
#include "ts/hal/mock/actuator_plant.hpp"
#include "ts/kernels/geometry/modified_dh.hpp"

namespace ts::hal::mock {

using PsmJoints = std::array<double, 6>;

struct PsmArmModel {
  std::array<kernels::geometry::DhRow, 6> rows{};
  Mat3 tooltip_rotation = Mat3::Identity();
  /// Discs 1-4 -> roll, wrist pitch, wrist yaw, jaw (dVRK ActuatorToJointPosition).
  Eigen::Matrix4d actuator_to_joint = Eigen::Matrix4d::Identity();
};

/// How the real arm differs from its model.
struct PsmModelErrors {
  PsmJoints joint_offset{};         ///< added to each joint's DH offset (rad; insertion m)
  double shaft_length_m = 0.0;      ///< added to the roll row's d (the tool shaft)
  double wrist_link_m = 0.0;        ///< added to the wrist yaw row's a (pitch axis to yaw axis)
  double wrist_backlash_rad = 0.0;  ///< play (full width) of each wrist joint's cable drive
};

/// The seeded errors of arm `seed` (SplitMix64, the same on every machine): joint offsets uniform
/// in +-0.5 deg, insertion offset in +-1 mm, shaft length in +-0.3 mm, wrist link in +-0.1 mm,
/// wrist backlash 0.2 to 0.4 deg.
[[nodiscard]] PsmModelErrors seeded_model_errors(std::uint64_t seed) noexcept;

/// The real arm's kinematics: the model with the errors applied.
class PsmTrueArm {
 public:
  PsmTrueArm() = default;
  PsmTrueArm(const PsmArmModel& model, const PsmModelErrors& errors);
  /// B_T_tip of the real arm when its joints are at q (as the coupling and encoders report them,
  /// i.e. before the offsets the controller does not know).
  [[nodiscard]] Pose forward(const PsmJoints& q) const noexcept;
  [[nodiscard]] const PsmModelErrors& errors() const noexcept { return errors_; }
  [[nodiscard]] const PsmArmModel& model() const noexcept { return model_; }

 private:
  PsmArmModel model_;
  std::array<kernels::geometry::DhRow, 6> true_rows_{};
  PsmModelErrors errors_;
};

class PsmPlant final : public fw::Plant {
 public:
  PsmPlant(const PsmArmModel& model, const PsmModelErrors& errors, std::uint64_t seed, std::uint8_t board_a = 6,
           std::uint8_t board_b = 7);

  void drive(std::uint8_t board_id, int axis, const fw::MotorDrive& d) noexcept override {
    actuators_.drive(board_id, axis, d);
  }
  void advance(std::int64_t dt_ns) noexcept override;
  [[nodiscard]] fw::MotorSense sense(std::uint8_t board_id, int axis) const noexcept override {
    return actuators_.sense(board_id, axis);
  }
  /// The presence switches (ActuatorPlant: tool and sterile adapter on board B; set them through
  /// actuators()).
  [[nodiscard]] std::uint32_t digital_inputs(std::uint8_t board_id) const noexcept override {
    return actuators_.digital_inputs(board_id);
  }

  /// The probe held in the jaws: closing the jaw below `contact_rad` squeezes the probe, which
  /// pushes back with stiffness_Nm_per_rad x the overlap (plus damping while in contact), through
  /// the coupling onto discs 1-4. Off until called.
  void grasp(double contact_rad, double stiffness_Nm_per_rad = 2.0, double damping_Nms_per_rad = 0.02) noexcept {
    grasp_ = true;
    grasp_contact_ = contact_rad;
    grasp_k_ = stiffness_Nm_per_rad;
    grasp_c_ = damping_Nms_per_rad;
  }
  /// Ground truth: the jaw angle (coupled from the discs) and the squeeze on the probe (Nm, >= 0).
  [[nodiscard]] double jaw() const noexcept;
  [[nodiscard]] double grip_effort() const noexcept { return grip_; }

  /// Puts the arm at joints q and jaw (through the inverse coupling), at rest, the backlash centred.
  void place(const PsmJoints& q, double jaw = 0.0) noexcept;

  /// The board emulator's simulation side channel (fw::Plant, port.hpp). Truth layout
  /// (kSimTruthValues doubles): seed, B_T_tip rotation (9, row-major) and translation (3, m), the
  /// true joints (6), jaw (rad), grip effort (Nm). Place layout (kSimPlaceValues): joints (6), jaw,
  /// then the grasp contact angle (rad; NaN = no probe held).
  static constexpr std::size_t kSimTruthValues = 21;
  static constexpr std::size_t kSimPlaceValues = 8;
  [[nodiscard]] std::size_t sim_truth(std::span<double> out) const noexcept override;
  [[nodiscard]] bool sim_place(std::span<const double> values) noexcept override;
  [[nodiscard]] std::uint64_t seed() const noexcept { return seed_; }

  /// Joints from the actuators through the coupling (what exact encoders and the nominal coupling
  /// give; the controller sees these, quantised).
  [[nodiscard]] PsmJoints coupled_joints() const noexcept;
  /// The joints as they are: the wrist through its backlash.
  [[nodiscard]] const PsmJoints& joints() const noexcept { return joints_; }
  /// Ground truth: B_T_tip of the real arm now.
  [[nodiscard]] Pose true_tip() const noexcept { return arm_.forward(joints_); }
  [[nodiscard]] const PsmTrueArm& arm() const noexcept { return arm_; }
  [[nodiscard]] ActuatorPlant& actuators() noexcept { return actuators_; }
  [[nodiscard]] const ActuatorPlant& actuators() const noexcept { return actuators_; }

 private:
  void advance_step(std::int64_t dt_ns, bool draw_noise) noexcept;
  void follow_backlash() noexcept;

  ActuatorPlant actuators_;
  PsmTrueArm arm_;
  PsmJoints joints_{};
  std::uint64_t seed_ = 0;
  bool grasp_ = false;
  double grasp_contact_ = 0.0, grasp_k_ = 0.0, grasp_c_ = 0.0, grip_ = 0.0;
};

}  // namespace ts::hal::mock
