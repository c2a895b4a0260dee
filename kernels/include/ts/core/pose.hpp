// Poses, frames and units.
//
// Frames are named as in the paper (Zhan, Cartucho, Giannarou, Fig. 1):
//   B  PSM base; its origin is the remote centre of motion (RCM), as in the dVRK
//   C  left camera of the stereo endoscope, rectified (x right, y down, z forward along the view)
//   E  PSM end effector (tool tip frame of the dVRK kinematics)
//   M  KeyDot marker on the ultrasound probe
//   P  tissue / probe contact point; P* the desired contact point, M* and E* the desired marker
//      and end-effector poses.
// A pose is an Eigen::Isometry3d. `T_a_b` (read "a from b") maps coordinates expressed in frame b
// into frame a:  p_a = T_a_b * p_b,  and T_a_c = T_a_b * T_b_c. The paper writes it aTb.
// Inside the program every length is in metres and every angle in radians; millimetres and degrees
// appear only at the user's edge (CLI options, tables, reports), converted with the helpers below.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

namespace ts {

using Pose = Eigen::Isometry3d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

inline constexpr double kPi = std::numbers::pi;

[[nodiscard]] constexpr double mm_to_m(double mm) noexcept { return mm * 1e-3; }
[[nodiscard]] constexpr double m_to_mm(double m) noexcept { return m * 1e3; }
[[nodiscard]] constexpr double deg_to_rad(double deg) noexcept { return deg * (kPi / 180.0); }
[[nodiscard]] constexpr double rad_to_deg(double rad) noexcept { return rad * (180.0 / kPi); }

/// A pose from a rotation matrix and a translation (metres).
[[nodiscard]] inline Pose make_pose(const Mat3& R, const Vec3& t) {
  Pose T = Pose::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

/// A pose from an axis-angle rotation (axis need not be unit; zero axis = no rotation) and a translation.
[[nodiscard]] inline Pose make_pose(const Vec3& axis, double angle_rad, const Vec3& t) {
  const double n = axis.norm();
  const Mat3 R = n > 0.0 ? Eigen::AngleAxisd(angle_rad, axis / n).toRotationMatrix() : Mat3::Identity();
  return make_pose(R, t);
}

/// Rotation angle (radians, in [0, pi]) of a rotation matrix, robust near 0 and pi.
[[nodiscard]] inline double rotation_angle(const Mat3& R) {
  // atan2 of |axis * sin| and cos avoids acos's loss of precision at small angles.
  const Vec3 s{R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1)};
  const double sin_part = 0.5 * s.norm();
  const double cos_part = 0.5 * (R.trace() - 1.0);
  return std::atan2(sin_part, cos_part);
}

/// Difference between two poses of the same frame: translation distance (metres) and the angle
/// (radians) of the relative rotation. Symmetric in its arguments.
struct PoseError {
  double translation_m = 0.0;
  double rotation_rad = 0.0;
};
[[nodiscard]] inline PoseError pose_error(const Pose& T_ref, const Pose& T_est) {
  const Mat3 dR = T_ref.linear().transpose() * T_est.linear();
  return {(T_est.translation() - T_ref.translation()).norm(), rotation_angle(dR)};
}

/// True when every coefficient is finite and the linear part is a rotation within `tol`
/// (orthonormal, determinant +1). Commands failing this never reach the arm.
[[nodiscard]] inline bool is_valid_pose(const Pose& T, double tol = 1e-6) {
  if (!T.matrix().allFinite()) {
    return false;
  }
  const Mat3 R = T.linear();
  return (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff() <= tol && std::abs(R.determinant() - 1.0) <= tol;
}

/// Re-orthonormalises a nearly-rotation matrix (closest rotation in the Frobenius sense, via SVD).
[[nodiscard]] Mat3 nearest_rotation(const Mat3& M);

}  // namespace ts
