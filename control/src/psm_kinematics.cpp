#include "ts/control/psm_kinematics.hpp"

#include <algorithm>
#include <cmath>

namespace ts::control {
namespace {

constexpr double kHalfPi = kPi / 2.0;

using kernels::geometry::dh_transform;

Vec3 rotation_error(const Mat3& goal, const Mat3& current) {
  const Eigen::AngleAxisd aa(goal * current.transpose());
  return aa.angle() * aa.axis();
}

}  // namespace

ToolModel large_needle_driver_400006() {
  ToolModel t;
  t.name = "LARGE_NEEDLE_DRIVER_400006";
  t.rows = {{{0.0, 0.0, 0.4162, 0.0, false, -4.538, 4.538},
             {-kHalfPi, 0.0, 0.0, -kHalfPi, false, -1.396, 1.396},
             {-kHalfPi, 0.0091, 0.0, -kHalfPi, false, -1.396, 1.396}}};
  t.tooltip_rotation << 0, -1, 0, 0, 0, 1, -1, 0, 0;
  t.actuator_to_joint << -1.5632, 0, 0, 0,  //
      0, 1.0186, 0, 0,                      //
      0, -0.8306, 0.6089, 0.6089,           //
      0, 0, -1.2177, 1.2177;
  t.jaw_min = deg_to_rad(-40.0);
  t.jaw_max = deg_to_rad(80.0);
  t.has_engage = true;  // roll +-260 deg, wrist +-15 deg
  t.engage_lower = {deg_to_rad(-260.0), deg_to_rad(-15.0), deg_to_rad(-15.0), 0.0};
  t.engage_upper = {deg_to_rad(260.0), deg_to_rad(15.0), deg_to_rad(15.0), 0.0};
  return t;
}

ToolModel cadiere_forceps_400049() {
  ToolModel t = large_needle_driver_400006();  // same wrist rows, tooltip offset and coupling
  t.name = "CADIERE_FORCEPS_400049";
  t.jaw_min = deg_to_rad(-20.0);
  t.jaw_max = deg_to_rad(80.0);
  t.engage_lower = {deg_to_rad(-260.0), deg_to_rad(-10.0), deg_to_rad(-10.0), 0.0};  // wrist +-10 deg
  t.engage_upper = {deg_to_rad(260.0), deg_to_rad(10.0), deg_to_rad(10.0), 0.0};
  return t;
}

std::array<DhRow, 3> PsmKinematics::classic_arm_rows() noexcept {
  return {{
      {kHalfPi, 0.0, 0.0, kHalfPi, false, -1.588, 1.588},    // outer yaw
      {-kHalfPi, 0.0, 0.0, -kHalfPi, false, -0.925, 0.925},  // outer pitch
      {kHalfPi, 0.0, 0.0, -0.4318, true, 0.0, 0.24},         // insertion
  }};
}

PsmKinematics::PsmKinematics(ToolModel tool) : PsmKinematics(classic_arm_rows(), std::move(tool)) {}

PsmKinematics::PsmKinematics(const std::array<DhRow, 3>& arm_rows, ToolModel tool) : tool_(std::move(tool)) {
  for (int i = 0; i < 3; ++i) {
    rows_[static_cast<std::size_t>(i)] = arm_rows[static_cast<std::size_t>(i)];
  }
  for (int i = 0; i < 3; ++i) {
    rows_[static_cast<std::size_t>(3 + i)] = tool_.rows[static_cast<std::size_t>(i)];
  }
}

PsmKinematics PsmKinematics::corrected(const KinematicCorrections& c) const {
  PsmKinematics k = *this;
  for (std::size_t i = 0; i < k.rows_.size(); ++i) k.rows_[i].offset += c.joint_offset[i];
  k.rows_[3].d += c.shaft_length_m;
  k.rows_[5].a += c.wrist_link_m;
  return k;
}

Pose PsmKinematics::forward(const JointVector& q) const {
  Pose P;
  P.matrix() = kernels::geometry::dh_chain(rows_.data(), q.data(), 6);
  P.linear() = P.linear() * tool_.tooltip_rotation;
  return P;
}

Eigen::Matrix<double, 6, 6> PsmKinematics::jacobian(const JointVector& q) const {
  std::array<Eigen::Matrix4d, 6> frames;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (std::size_t i = 0; i < 6; ++i) {
    T = T * dh_transform(rows_[i], q[i]);
    frames[i] = T;
  }
  const Vec3 tip = T.block<3, 1>(0, 3);
  Eigen::Matrix<double, 6, 6> J;
  for (std::size_t i = 0; i < 6; ++i) {
    const Vec3 z = frames[i].block<3, 1>(0, 2);  // the joint acts about / along frame i's z
    const Vec3 o = frames[i].block<3, 1>(0, 3);
    if (rows_[i].prismatic) {
      J.block<3, 1>(0, static_cast<int>(i)) = z;
      J.block<3, 1>(3, static_cast<int>(i)).setZero();
    } else {
      J.block<3, 1>(0, static_cast<int>(i)) = z.cross(tip - o);
      J.block<3, 1>(3, static_cast<int>(i)) = z;
    }
  }
  return J;
}

double PsmKinematics::shaft_inside(double insertion) const noexcept { return insertion + rows_[2].offset + rows_[3].d; }

Status PsmKinematics::check_limits(const JointVector& q) const {
  static constexpr const char* kNames[6] = {"outer yaw", "outer pitch", "insertion",
                                            "roll",      "wrist pitch", "wrist yaw"};
  for (std::size_t i = 0; i < 6; ++i) {
    if (!std::isfinite(q[i]) || q[i] < rows_[i].q_min - 1e-9 || q[i] > rows_[i].q_max + 1e-9) {
      return Status::error("%s %.4f %s is outside %.4f..%.4f", kNames[i], q[i], rows_[i].prismatic ? "m" : "rad",
                           rows_[i].q_min, rows_[i].q_max);
    }
  }
  return Status::ok();
}

Status PsmKinematics::inverse(const Pose& goal, const JointVector& seed, JointVector& q) const {
  const Vec3 p = goal.translation();
  if (!p.allFinite() || !goal.linear().allFinite()) {
    return Status::error("inverse kinematics: the goal is not finite");
  }
  if (p.norm() < kMinGoalDistance_m) {
    return Status::error("inverse kinematics: goal %.2f mm from the remote centre of motion (minimum %.0f mm)",
                         p.norm() * 1e3, kMinGoalDistance_m * 1e3);
  }
  // Seeds: the current joints, then a guess from the goal's distance (the tip moves along the
  // shaft, 6.5 mm above the RCM at zero insertion) with the wrist in four roll positions.
  std::array<JointVector, 5> seeds{};
  seeds[0] = seed;
  for (int k = 1; k < 5; ++k) {
    JointVector s = seed;
    s[2] = std::clamp(p.norm() + 0.0065, rows_[2].q_min, rows_[2].q_max);
    s[3] = (k - 1) * kHalfPi - kPi / 2.0;
    s[4] = s[5] = 0.0;
    seeds[static_cast<std::size_t>(k)] = s;
  }
  double best_err = 1e9;
  JointVector best{};
  for (const JointVector& s : seeds) {
    JointVector x = s;
    double err = 1e9;
    for (int it = 0; it < 200; ++it) {
      const Pose f = forward(x);
      Eigen::Matrix<double, 6, 1> e;
      e.head<3>() = p - f.translation();
      e.tail<3>() = rotation_error(goal.linear(), f.linear());
      err = e.norm();
      if (err < 1e-12) {
        break;
      }
      const Eigen::Matrix<double, 6, 6> J = jacobian(x);
      const double lambda2 = err > 1e-3 ? 1e-4 : 1e-10;  // damped far away, Gauss-Newton near
      const Eigen::Matrix<double, 6, 1> dq =
          J.transpose() * (J * J.transpose() + lambda2 * Eigen::Matrix<double, 6, 6>::Identity()).ldlt().solve(e);
      for (std::size_t i = 0; i < 6; ++i) {
        x[i] += dq[static_cast<int>(i)];
      }
    }
    // Revolute joints back into their range where a turn away is equivalent.
    for (std::size_t i = 0; i < 6; ++i) {
      if (!rows_[i].prismatic) {
        while (x[i] > rows_[i].q_max && x[i] - 2 * kPi >= rows_[i].q_min) {
          x[i] -= 2 * kPi;
        }
        while (x[i] < rows_[i].q_min && x[i] + 2 * kPi <= rows_[i].q_max) {
          x[i] += 2 * kPi;
        }
      }
    }
    if (err < 1e-9 && check_limits(x).is_ok()) {
      best = x;
      best_err = err;
      break;
    }
    if (err < best_err) {
      best_err = err;
      best = x;
    }
  }
  if (best_err > 1e-9) {
    return Status::error("inverse kinematics: goal out of reach (residual %.3g after every seed)", best_err);
  }
  if (const Status s = check_limits(best); !s) {
    return s;
  }
  if (shaft_inside(best[2]) < kMinShaftInside_m) {
    return Status::error(
        "inverse kinematics: the shaft's end would be %.1f mm inside the remote centre of motion (minimum %.0f mm)",
        shaft_inside(best[2]) * 1e3, kMinShaftInside_m * 1e3);
  }
  q = best;
  return Status::ok();
}

std::array<double, 7> PsmKinematics::actuator_to_joint(const std::array<double, 7>& actuator) const {
  std::array<double, 7> j = actuator;
  const Eigen::Vector4d a(actuator[3], actuator[4], actuator[5], actuator[6]);
  const Eigen::Vector4d v = tool_.actuator_to_joint * a;
  for (int i = 0; i < 4; ++i) {
    j[static_cast<std::size_t>(3 + i)] = v[i];
  }
  return j;
}

std::array<double, 7> PsmKinematics::joint_to_actuator(const std::array<double, 7>& joint) const {
  std::array<double, 7> a = joint;
  const Eigen::Vector4d v(joint[3], joint[4], joint[5], joint[6]);
  const Eigen::Vector4d x = tool_.actuator_to_joint.partialPivLu().solve(v);
  for (int i = 0; i < 4; ++i) {
    a[static_cast<std::size_t>(3 + i)] = x[i];
  }
  return a;
}

}  // namespace ts::control
