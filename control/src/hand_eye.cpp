#include "ts/control/hand_eye.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

namespace ts::control {

namespace {

// Rotation axis (unit) and angle of R.
void axis_angle(const Mat3& R, Vec3& axis, double& angle) {
  const Eigen::AngleAxisd aa(R);
  axis = aa.axis();
  angle = aa.angle();
}

// A 3x3 matrix from a column-major 9-vector, scaled to determinant +1.
Mat3 rotation_from_vec(const Eigen::Matrix<double, 9, 1>& v) {
  Mat3 M = Eigen::Map<const Mat3>(v.data());
  const double det = M.determinant();
  const double scale = (det < 0.0 ? -1.0 : 1.0) / std::cbrt(std::abs(det));
  return nearest_rotation(scale * M);
}

std::string deg(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f deg", v);
  return b;
}

}  // namespace

PoseDiversity pose_diversity(std::span<const HandEyeSample> samples, double min_rotation_deg,
                             double min_axis_spread_deg) {
  PoseDiversity d;
  if (samples.size() < 3) {
    d.reason = "only " + std::to_string(samples.size()) +
               " poses: hand-eye calibration needs at least 3 (15 or more "
               "recommended)";
    return d;
  }
  std::vector<Vec3> axes;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    for (std::size_t j = i + 1; j < samples.size(); ++j) {
      Vec3 axis;
      double angle = 0.0;
      axis_angle(samples[i].B_T_E.linear().transpose() * samples[j].B_T_E.linear(), axis, angle);
      d.max_rotation_deg = std::max(d.max_rotation_deg, rad_to_deg(angle));
      if (rad_to_deg(angle) >= min_rotation_deg) axes.push_back(axis);
    }
  }
  for (std::size_t a = 0; a < axes.size(); ++a) {
    for (std::size_t b = a + 1; b < axes.size(); ++b) {
      // Axes are lines: an axis and its opposite are the same.
      const double c = std::min(1.0, std::abs(axes[a].dot(axes[b])));
      d.axis_spread_deg = std::max(d.axis_spread_deg, rad_to_deg(std::acos(c)));
    }
  }
  if (d.max_rotation_deg < min_rotation_deg) {
    d.reason = "the end effector rotates by at most " + deg(d.max_rotation_deg) +
               " between poses (pure translation?): rotate the tool by at least " + deg(min_rotation_deg) +
               ", about the shaft and across it";
    return d;
  }
  if (d.axis_spread_deg < min_axis_spread_deg) {
    d.reason = "all rotations between poses share one axis (spread " + deg(d.axis_spread_deg) +
               "): rotate the tool about at least two different axes (about the shaft and across it)";
    return d;
  }
  d.ok = true;
  return d;
}

HandEyeResult solve_hand_eye_shah(std::span<const HandEyeSample> samples) {
  for (std::size_t i = 0; i < samples.size(); ++i) {
    if (!samples[i].B_T_E.matrix().allFinite() || !samples[i].C_T_M.matrix().allFinite()) {
      throw std::invalid_argument("hand-eye: pose " + std::to_string(i) + " is not finite");
    }
  }
  HandEyeResult r;
  r.diversity = pose_diversity(samples);
  if (!r.diversity.ok) throw std::invalid_argument("hand-eye: " + r.diversity.reason);
  const auto n = samples.size();
  // Rotations: K vec(R_X) = n vec(R_Z) with K = sum kron(R_B, R_A).
  Eigen::Matrix<double, 9, 9> K = Eigen::Matrix<double, 9, 9>::Zero();
  for (const auto& s : samples) {
    const Mat3 RA = s.C_T_M.linear(), RB = s.B_T_E.linear();
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) K.block<3, 3>(3 * a, 3 * b) += RB(a, b) * RA;
  }
  const Eigen::JacobiSVD<Eigen::Matrix<double, 9, 9>> svd(K, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3 RX = rotation_from_vec(svd.matrixV().col(0));
  const Mat3 RZ = rotation_from_vec(svd.matrixU().col(0));
  // Translations: R_A t_X - t_Z = R_Z t_B - t_A.
  Eigen::MatrixXd A(3 * static_cast<Eigen::Index>(n), 6);
  Eigen::VectorXd b(3 * static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    const auto row = 3 * static_cast<Eigen::Index>(i);
    A.block<3, 3>(row, 0) = samples[i].C_T_M.linear();
    A.block<3, 3>(row, 3) = -Mat3::Identity();
    b.segment<3>(row) = RZ * samples[i].B_T_E.translation() - samples[i].C_T_M.translation();
  }
  const Eigen::VectorXd t = A.colPivHouseholderQr().solve(b);
  const Pose X = make_pose(RX, t.head<3>());  // M_T_E
  r.C_T_B = make_pose(RZ, t.tail<3>());
  r.E_T_M = X.inverse();
  r.poses = static_cast<int>(n);
  double se_r = 0.0, se_t = 0.0;
  for (const auto& s : samples) {
    const auto e = pose_error(s.C_T_M, r.C_T_B * s.B_T_E * r.E_T_M);
    se_r += e.rotation_rad * e.rotation_rad;
    se_t += e.translation_m * e.translation_m;
  }
  r.rms_rotation_deg = rad_to_deg(std::sqrt(se_r / static_cast<double>(n)));
  r.rms_translation_mm = m_to_mm(std::sqrt(se_t / static_cast<double>(n)));
  return r;
}

std::vector<JointVector> hand_eye_targets(const JointVector& centre, const PsmKinematics& kin,
                                          const HandEyeCollectionParams& p) {
  // SplitMix64 (the same generator on every platform) for reproducible targets.
  std::uint64_t state = p.seed;
  auto uniform = [&state]() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z ^= z >> 31;
    return 2.0 * (static_cast<double>(z >> 11) * 0x1.0p-53) - 1.0;  // [-1, 1)
  };
  std::vector<JointVector> out;
  for (int k = 0; k < p.max_targets; ++k) {
    JointVector q = centre;
    q[0] += deg_to_rad(p.outer_deg) * uniform();
    q[1] += deg_to_rad(p.outer_deg) * uniform();
    q[2] += mm_to_m(p.insertion_mm) * uniform();
    q[3] += deg_to_rad(p.roll_deg) * uniform();
    q[4] += deg_to_rad(p.wrist_deg) * uniform();
    q[5] += deg_to_rad(p.wrist_deg) * uniform();
    for (std::size_t i = 0; i < q.size(); ++i) q[i] = std::clamp(q[i], kin.rows()[i].q_min, kin.rows()[i].q_max);
    out.push_back(q);
  }
  return out;
}

HandEyeCollection collect_hand_eye(std::span<const JointVector> targets, const PsmKinematics& kin, int wanted,
                                   const std::function<bool(const JointVector&, JointVector&)>& move,
                                   const std::function<std::optional<Pose>()>& observe) {
  HandEyeCollection c;
  for (const auto& q : targets) {
    if (static_cast<int>(c.samples.size()) >= wanted) break;
    JointVector measured{};
    if (!move(q, measured)) continue;
    ++c.visited;
    const auto seen = observe();
    if (!seen) {
      ++c.unseen;
      continue;
    }
    c.samples.push_back({kin.forward(measured), *seen});
  }
  return c;
}

}  // namespace ts::control
