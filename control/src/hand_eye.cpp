#include "ts/control/hand_eye.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "ts/core/splitmix.hpp"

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

HandEyeResult solve_hand_eye_shah_robust(std::span<const HandEyeSample> samples, std::vector<std::size_t>& kept,
                                         double max_rotation_deg, double max_translation_mm, std::size_t min_poses) {
  kept.resize(samples.size());
  for (std::size_t i = 0; i < kept.size(); ++i) kept[i] = i;
  std::vector<HandEyeSample> used(samples.begin(), samples.end());
  for (;;) {
    HandEyeResult r = solve_hand_eye_shah(used);
    std::size_t worst = 0;
    double worst_score = 0.0;
    for (std::size_t i = 0; i < used.size(); ++i) {
      const auto e = pose_error(used[i].C_T_M, r.C_T_B * used[i].B_T_E * r.E_T_M);
      const double score =
          std::max(rad_to_deg(e.rotation_rad) / max_rotation_deg, m_to_mm(e.translation_m) / max_translation_mm);
      if (score > worst_score) {
        worst_score = score;
        worst = i;
      }
    }
    if (worst_score <= 1.0 || used.size() <= min_poses) return r;
    used.erase(used.begin() + static_cast<std::ptrdiff_t>(worst));
    kept.erase(kept.begin() + static_cast<std::ptrdiff_t>(worst));
  }
}

std::vector<JointVector> hand_eye_targets(const JointVector& centre, const PsmKinematics& kin,
                                          const HandEyeCollectionParams& p) {
  SplitMix64 rng(p.seed);  // reproducible targets on every platform
  auto uniform = [&rng]() { return rng.symmetric(); };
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
    c.joints.push_back(measured);
  }
  return c;
}

namespace {

constexpr int kPoseParams = 12;  // C_T_B, E_T_M: rotation vector, translation each
constexpr int kCorrections = 5;  // outer pitch, insertion, roll, wrist pitch offsets, wrist link
constexpr int kParams = kPoseParams + kCorrections;
using ParamVector = Eigen::Matrix<double, kParams, 1>;

Pose perturbed(const Pose& T, const Vec3& w, const Vec3& v) {
  const double angle = w.norm();
  const Mat3 dR = angle > 0.0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() : Mat3::Identity();
  return make_pose(T.linear() * dR, T.translation() + v);
}

KinematicCorrections corrections_of(const ParamVector& x) {
  KinematicCorrections c;
  c.joint_offset[1] = x[kPoseParams + 0];
  c.joint_offset[2] = x[kPoseParams + 1];
  c.joint_offset[3] = x[kPoseParams + 2];
  c.joint_offset[4] = x[kPoseParams + 3];
  c.wrist_link_m = x[kPoseParams + 4];
  return c;
}

struct KinematicProblem {
  std::span<const KinematicSample> samples;
  const PsmKinematics& nominal;
  Pose C_T_B0, E_T_M0;
  double inv_sigma_r, inv_sigma_t;
  std::array<double, kCorrections> inv_prior;

  [[nodiscard]] Eigen::Index residual_count() const {
    return 6 * static_cast<Eigen::Index>(samples.size()) + kCorrections;
  }
  [[nodiscard]] Pose C_T_B(const ParamVector& x) const { return perturbed(C_T_B0, x.segment<3>(0), x.segment<3>(3)); }
  [[nodiscard]] Pose E_T_M(const ParamVector& x) const { return perturbed(E_T_M0, x.segment<3>(6), x.segment<3>(9)); }
  void residuals(const ParamVector& x, Eigen::VectorXd& r) const {
    r.resize(residual_count());
    const PsmKinematics kin = nominal.corrected(corrections_of(x));
    const Pose B = C_T_B(x), E = E_T_M(x);
    for (std::size_t i = 0; i < samples.size(); ++i) {
      const Pose D = (B * kin.forward(samples[i].q) * E).inverse() * samples[i].C_T_M;
      const Eigen::AngleAxisd aa(D.linear());
      const auto row = 6 * static_cast<Eigen::Index>(i);
      r.segment<3>(row) = inv_sigma_r * aa.angle() * aa.axis();
      r.segment<3>(row + 3) = inv_sigma_t * D.translation();
    }
    for (int k = 0; k < kCorrections; ++k) {
      r[residual_count() - kCorrections + k] = inv_prior[static_cast<std::size_t>(k)] * x[kPoseParams + k];
    }
  }
};

}  // namespace

KinematicCalibration refine_kinematics(std::span<const KinematicSample> samples, const PsmKinematics& nominal,
                                       const HandEyeResult& initial, const KinematicCalibrationParams& params) {
  if (samples.size() < 6) {
    throw std::invalid_argument("kinematic calibration: only " + std::to_string(samples.size()) +
                                " poses: it needs at least 6 (15 or more recommended)");
  }
  std::vector<HandEyeSample> nominal_samples;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const auto& q = samples[i].q;
    if (!samples[i].C_T_M.matrix().allFinite() ||
        !std::all_of(q.begin(), q.end(), [](double v) { return std::isfinite(v); })) {
      throw std::invalid_argument("kinematic calibration: pose " + std::to_string(i) + " is not finite");
    }
    nominal_samples.push_back({nominal.forward(q), samples[i].C_T_M});
  }
  KinematicCalibration out;
  out.hand_eye.diversity = pose_diversity(nominal_samples);
  if (!out.hand_eye.diversity.ok) {
    throw std::invalid_argument("kinematic calibration: " + out.hand_eye.diversity.reason);
  }
  const double deg = deg_to_rad(1.0);
  KinematicProblem P{samples,
                     nominal,
                     initial.C_T_B,
                     initial.E_T_M,
                     1.0 / (params.marker_rotation_sigma_deg * deg),
                     1.0 / mm_to_m(params.marker_translation_sigma_mm),
                     {1.0 / (params.joint_offset_prior_deg * deg), 1.0 / mm_to_m(params.insertion_prior_mm),
                      1.0 / (params.joint_offset_prior_deg * deg), 1.0 / (params.joint_offset_prior_deg * deg),
                      1.0 / mm_to_m(params.wrist_link_prior_mm)}};
  const Eigen::Index m = P.residual_count();
  ParamVector x = ParamVector::Zero();
  Eigen::VectorXd r, rp, rm;
  P.residuals(x, r);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  Eigen::MatrixXd J(m, kParams);
  Eigen::Matrix<double, kParams, kParams> H;
  auto linearise = [&] {
    for (int k = 0; k < kParams; ++k) {
      // Central differences: 1 urad for the angles, 0.1 um for the lengths.
      const bool length = (k >= 3 && k < 6) || (k >= 9 && k < 12) || k == kPoseParams + 1 || k == kPoseParams + 4;
      const double h = length ? 1e-7 : 1e-6;
      ParamVector xp = x, xm = x;
      xp[k] += h;
      xm[k] -= h;
      P.residuals(xp, rp);
      P.residuals(xm, rm);
      J.col(k) = (rp - rm) / (2.0 * h);
    }
    H = J.transpose() * J;
  };
  linearise();
  for (out.iterations = 0; out.iterations < params.max_iterations; ++out.iterations) {
    const ParamVector g = J.transpose() * r;
    Eigen::Matrix<double, kParams, kParams> A = H;
    A.diagonal() *= 1.0 + lambda;
    const ParamVector dx = A.ldlt().solve(-g);
    if (!dx.allFinite()) break;
    const ParamVector xn = x + dx;
    Eigen::VectorXd rn;
    P.residuals(xn, rn);
    const double cost_n = rn.squaredNorm();
    if (cost_n < cost) {
      const double gain = cost - cost_n;
      x = xn;
      r = rn;
      cost = cost_n;
      lambda = std::max(lambda / 3.0, 1e-12);
      if (gain < 1e-12 * cost || dx.norm() < 1e-12) break;
      linearise();
    } else {
      lambda *= 4.0;
      if (lambda > 1e12) break;
    }
  }
  out.corrections = corrections_of(x);
  const Eigen::Matrix<double, kParams, kParams> cov =
      H.ldlt().solve(Eigen::Matrix<double, kParams, kParams>::Identity());
  ParamVector sd;
  for (int k = 0; k < kParams; ++k) sd[k] = std::sqrt(std::max(0.0, cov(k, k)));
  out.sigma = corrections_of(sd);
  out.hand_eye.C_T_B = P.C_T_B(x);
  out.hand_eye.E_T_M = P.E_T_M(x);
  out.hand_eye.poses = static_cast<int>(samples.size());
  const PsmKinematics kin = nominal.corrected(out.corrections);
  double se_r = 0.0, se_t = 0.0;
  for (const auto& s : samples) {
    const auto e = pose_error(s.C_T_M, out.hand_eye.C_T_B * kin.forward(s.q) * out.hand_eye.E_T_M);
    se_r += e.rotation_rad * e.rotation_rad;
    se_t += e.translation_m * e.translation_m;
  }
  const auto n = static_cast<double>(samples.size());
  out.hand_eye.rms_rotation_deg = rad_to_deg(std::sqrt(se_r / n));
  out.hand_eye.rms_translation_mm = m_to_mm(std::sqrt(se_t / n));
  return out;
}

}  // namespace ts::control
