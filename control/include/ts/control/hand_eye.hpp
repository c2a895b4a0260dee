// Hand-eye calibration of the probe marker and the camera (paper Sec. III-B): from N pairs of
// (B_T_E from the arm's kinematics, C_T_M from the marker tracker) find C_T_B (the PSM base in the
// camera) and E_T_M (the marker on the end effector), with
//     C_T_M_i = C_T_B * B_T_E_i * E_T_M        for every pose i.
// This is the robot-world/hand-eye problem A_i X = Z B_i with A_i = C_T_M_i, X = M_T_E, Z = C_T_B,
// B_i = B_T_E_i, solved by Shah's Kronecker-product method (M. Shah, "Solving the robot-world /
// hand-eye calibration problem using the Kronecker product", J. Mechanisms Robotics 5(3), 2013):
// the rotations from the leading singular vectors of sum_i kron(R_B_i, R_A_i) (scaled to
// determinant 1 and projected onto SO(3)), then both translations by linear least squares.
// OpenCV's calibrateRobotWorldHandEye(CALIB_ROBOT_WORLD_HAND_EYE_SHAH) solves the same problem; the
// tests compare the two.
#pragma once

#include <span>
#include <string>

#include "ts/core/pose.hpp"

namespace ts::control {

struct HandEyeSample {
  Pose B_T_E;  ///< end effector in the PSM base (kinematics, measured_cp)
  Pose C_T_M;  ///< marker in the camera (MarkerTracker), at the same instant
};

/// Whether a set of poses can determine the calibration: it needs at least 3 poses and rotations
/// of the end effector about at least two clearly different axes (pure translations, or rotations
/// about one axis only, leave part of the solution free).
struct PoseDiversity {
  bool ok = false;
  double max_rotation_deg = 0.0;  ///< largest rotation between two poses
  double axis_spread_deg = 0.0;   ///< largest angle between the axes of two such rotations
  std::string reason;             ///< what is missing and what to do, when not ok
};
/// min_rotation_deg: relative rotations smaller than this do not count; min_axis_spread_deg: the
/// least angle between two counted rotation axes.
[[nodiscard]] PoseDiversity pose_diversity(std::span<const HandEyeSample> samples, double min_rotation_deg = 10.0,
                                           double min_axis_spread_deg = 20.0);

struct HandEyeResult {
  Pose C_T_B = Pose::Identity();
  Pose E_T_M = Pose::Identity();
  int poses = 0;
  /// Residuals of C_T_M_i against C_T_B B_T_E_i E_T_M over the poses: RMS rotation (deg) and
  /// translation (mm).
  double rms_rotation_deg = 0.0;
  double rms_translation_mm = 0.0;
  PoseDiversity diversity;
};

/// Shah's solution. Throws std::invalid_argument naming what is wrong (fewer than 3 samples,
/// non-finite poses, a degenerate pose set: the pose_diversity() reason).
[[nodiscard]] HandEyeResult solve_hand_eye_shah(std::span<const HandEyeSample> samples);

}  // namespace ts::control
