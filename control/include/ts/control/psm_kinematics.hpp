// Classic PSM kinematics: modified DH forward kinematics, the geometric Jacobian and inverse
// kinematics under the remote-centre-of-motion rules (../shared/research/dvrk_protocol.md section 7).
//
// Frames: B = the PSM base frame, origin at the remote centre of motion (RCM); the tool tip frame
// after the tool's tooltip rotation. Units: radians and metres. Joints q = (outer yaw, outer pitch,
// insertion, roll, wrist pitch, wrist yaw); the jaw is separate (held closed by effort).
// Each DH row: T_i = Rx(alpha) Tx(A) Rz(theta) Tz(D), theta += offset + q (revolute) or
// D += offset + q (prismatic) (cisst robModifiedDH).
//
// The tool is configurable; the default is the paper's tool, the Cadiere forceps 400049, whose
// three wrist rows, tooltip offset and coupling equal those of the large needle driver 400006 (its
// jaw limits differ).
#pragma once

#include <Eigen/Dense>

#include <array>
#include <string>

#include "ts/core/pose.hpp"
#include "ts/core/status.hpp"
#include "ts/kernels/geometry/modified_dh.hpp"

namespace ts::control {

using DhRow = kernels::geometry::DhRow;

struct ToolModel {
  std::string name;
  std::array<DhRow, 3> rows;  ///< roll, wrist pitch, wrist yaw
  Mat3 tooltip_rotation = Mat3::Identity();
  /// Actuator (discs 1-4) to joint (roll, wrist pitch, wrist yaw, jaw) positions.
  Eigen::Matrix4d actuator_to_joint = Eigen::Matrix4d::Identity();
  double jaw_min = 0.0, jaw_max = 0.0;
  /// The tool-engage sweep (the dVRK tool file's "tool-engage-position"): roll, wrist pitch, wrist
  /// yaw and jaw positions (rad), each lower <= upper. PsmArm's engage visits upper, then lower,
  /// then its home, on roll and the wrist (the jaw holds by effort; its entry is not swept).
  /// has_engage false: the tool's file gives no range and the arm refuses to engage it.
  bool has_engage = false;
  std::array<double, 4> engage_lower{}, engage_upper{};
};

[[nodiscard]] ToolModel cadiere_forceps_400049();
[[nodiscard]] ToolModel large_needle_driver_400006();

using JointVector = std::array<double, 6>;

/// How a particular arm differs from its nominal model, as a kinematic calibration identifies it
/// (control/hand_eye refine_kinematics): each joint's offset added to its DH row's offset (rad;
/// the insertion's in m), the tool shaft's length added to the roll row's D and the wrist link
/// added to the wrist yaw row's A (m). The same convention as the bench world's model errors
/// (hal/mock PsmModelErrors).
struct KinematicCorrections {
  JointVector joint_offset{};
  double shaft_length_m = 0.0;
  double wrist_link_m = 0.0;
};

class PsmKinematics {
 public:
  /// RCM rules of the dVRK: no Cartesian goal within 1 mm of the RCM, and the shaft's end (the
  /// roll joint's frame) kept at least 45 + 2 mm inside it.
  static constexpr double kMinGoalDistance_m = 0.001;
  static constexpr double kMinShaftInside_m = 0.047;

  explicit PsmKinematics(ToolModel tool = cadiere_forceps_400049());
  /// With the arm's own three rows (outer yaw, outer pitch, insertion; e.g. from the lab's dVRK
  /// kinematics file, io::read_dvrk_psm_kinematics) instead of the Classic PSM's.
  PsmKinematics(const std::array<DhRow, 3>& arm_rows, ToolModel tool);
  /// The Classic PSM's arm rows (dvrk_protocol.md section 7).
  [[nodiscard]] static std::array<DhRow, 3> classic_arm_rows() noexcept;

  /// B_T_tip for joint positions q.
  [[nodiscard]] Pose forward(const JointVector& q) const;
  /// The geometric Jacobian in B: rows 0-2 tip linear velocity, rows 3-5 angular velocity.
  [[nodiscard]] Eigen::Matrix<double, 6, 6> jacobian(const JointVector& q) const;
  /// Joint positions reaching `goal` (B_T_tip), starting from `seed` (the current joints);
  /// error when the goal breaks the RCM rules, is out of reach or needs a joint beyond its limits
  /// (the reason names the joint and the value).
  [[nodiscard]] Status inverse(const Pose& goal, const JointVector& seed, JointVector& q) const;
  /// error naming the first joint outside its limits.
  [[nodiscard]] Status check_limits(const JointVector& q) const;
  /// Distance of the shaft's end inside the RCM along the shaft (m) for insertion q3.
  [[nodiscard]] double shaft_inside(double insertion) const noexcept;

  /// These kinematics with the corrections applied to the rows (the joint limits stay).
  [[nodiscard]] PsmKinematics corrected(const KinematicCorrections& c) const;

  [[nodiscard]] const std::array<DhRow, 6>& rows() const noexcept { return rows_; }
  [[nodiscard]] const ToolModel& tool() const noexcept { return tool_; }

  /// Actuator (7) <-> joint (6 + jaw) positions through the tool's coupling (identity for the
  /// first three).
  [[nodiscard]] std::array<double, 7> actuator_to_joint(const std::array<double, 7>& actuator) const;
  [[nodiscard]] std::array<double, 7> joint_to_actuator(const std::array<double, 7>& joint) const;

 private:
  ToolModel tool_;
  std::array<DhRow, 6> rows_;
};

}  // namespace ts::control
