#include "ts/control/servoing.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

namespace ts::control {

ProbeGeometry plate_probe_geometry(const KeyDot& marker, double body_height_m) {
  const Vec3 centre((KeyDot::kCols - 1 + 0.5) * marker.spacing_m, marker.spacing_m, -body_height_m);
  Mat3 R;
  R.col(0) = Vec3::UnitX();
  R.col(1) = -Vec3::UnitY();
  R.col(2) = -Vec3::UnitZ();
  return {"KeyDot plate probe (bench world)", make_pose(R, centre)};
}

PivotResult pivot_calibration(std::span<const Pose> C_T_M) {
  if (C_T_M.size() < 4) {
    throw std::invalid_argument("pivot calibration: " + std::to_string(C_T_M.size()) +
                                " poses; rock the probe about its contact point through at least 4");
  }
  // The rotations must span two axes: the spread of the marker's z axis and of its x axis.
  double spread_z = 0.0, spread_x = 0.0;
  for (std::size_t i = 1; i < C_T_M.size(); ++i) {
    spread_z = std::max(spread_z, rotation_angle(C_T_M[0].linear().transpose() * C_T_M[i].linear()));
    const Vec3 a = C_T_M[0].linear().col(2), b = C_T_M[i].linear().col(2);
    spread_x = std::max(spread_x, std::acos(std::clamp(a.dot(b), -1.0, 1.0)));
  }
  if (spread_z < deg_to_rad(10.0) || spread_x < deg_to_rad(5.0)) {
    throw std::invalid_argument("pivot calibration: the probe turned by only " + std::to_string(rad_to_deg(spread_z)) +
                                " deg: rock it by at least 10 deg in two directions about the contact point");
  }
  const auto n = static_cast<Eigen::Index>(C_T_M.size());
  Eigen::MatrixXd A(3 * n, 6);
  Eigen::VectorXd b(3 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Pose& T = C_T_M[static_cast<std::size_t>(i)];
    A.block<3, 3>(3 * i, 0) = T.linear();
    A.block<3, 3>(3 * i, 3) = -Mat3::Identity();
    b.segment<3>(3 * i) = -T.translation();
  }
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  PivotResult r{x.head<3>(), x.tail<3>(), 0.0};
  double se = 0.0;
  for (const auto& T : C_T_M) se += (T * r.p_M - r.p_C).squaredNorm();
  r.rms_mm = m_to_mm(std::sqrt(se / static_cast<double>(C_T_M.size())));
  return r;
}

PivotResult pivot_calibration_robust(std::span<const Pose> C_T_M, std::vector<std::size_t>* kept, double floor_mm) {
  PivotResult r = pivot_calibration(C_T_M);
  std::vector<double> res(C_T_M.size());
  for (std::size_t i = 0; i < C_T_M.size(); ++i) res[i] = m_to_mm((C_T_M[i] * r.p_M - r.p_C).norm());
  std::vector<double> sorted = res;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
  const double limit = std::max(3.0 * sorted[sorted.size() / 2], floor_mm);
  std::vector<std::size_t> in;
  std::vector<Pose> inliers;
  for (std::size_t i = 0; i < C_T_M.size(); ++i) {
    if (res[i] <= limit) {
      in.push_back(i);
      inliers.push_back(C_T_M[i]);
    }
  }
  if (in.size() < C_T_M.size() && in.size() >= 4) {
    r = pivot_calibration(inliers);
  } else {
    in.resize(C_T_M.size());
    for (std::size_t i = 0; i < in.size(); ++i) in[i] = i;
  }
  if (kept != nullptr) *kept = std::move(in);
  return r;
}

PivotPoseSelector::PivotPoseSelector(double min_separation_deg) : min_sep_rad_(deg_to_rad(min_separation_deg)) {}

bool PivotPoseSelector::offer(const Pose& C_T_M) {
  for (const Pose& T : poses_) {
    if (rotation_angle(T.linear().transpose() * C_T_M.linear()) < min_sep_rad_) return false;
  }
  if (!poses_.empty()) {
    spread_deg_ =
        std::max(spread_deg_, rad_to_deg(rotation_angle(poses_.front().linear().transpose() * C_T_M.linear())));
  }
  poses_.push_back(C_T_M);
  return true;
}

ProbeGeometry with_contact_point(ProbeGeometry probe, const Vec3& p_M) {
  probe.M_T_P.translation() = p_M;
  probe.name += " (pivot-calibrated contact point)";
  return probe;
}

namespace {

std::optional<Vec3> normal_at(ImageView<const float> normals, double u, double v, int window) {
  const int r = window / 2, u0 = static_cast<int>(std::lround(u)), v0 = static_cast<int>(std::lround(v));
  std::vector<double> c[3];
  for (int y = std::max(v0 - r, 0); y <= std::min(v0 + r, normals.height() - 1); ++y) {
    for (int x = std::max(u0 - r, 0); x <= std::min(u0 + r, normals.width() - 1); ++x) {
      const float* n = normals.row(y) + 3 * x;
      if (!std::isfinite(n[0]) || !std::isfinite(n[1]) || !std::isfinite(n[2])) continue;
      for (int k = 0; k < 3; ++k) c[k].push_back(static_cast<double>(n[k]));
    }
  }
  if (c[0].size() < 3) return std::nullopt;
  Vec3 m;
  for (int k = 0; k < 3; ++k) {
    std::nth_element(c[k].begin(), c[k].begin() + static_cast<std::ptrdiff_t>(c[k].size() / 2), c[k].end());
    m(k) = c[k][c[k].size() / 2];
  }
  return m.norm() > 1e-9 ? std::optional<Vec3>(m.normalized()) : std::nullopt;
}

// Rotates `from` towards `to` by at most max_angle (radians) and translates by at most max_dist.
Pose limited_step(const Pose& from, const Pose& to, double max_dist, double max_angle, bool& limited) {
  const Vec3 dp = to.translation() - from.translation();
  const double d = dp.norm();
  const Eigen::Quaterniond qa(from.linear()), qb(to.linear());
  const double angle = qa.angularDistance(qb);
  const double ft = d > max_dist ? max_dist / d : 1.0;
  const double fr = angle > max_angle ? max_angle / angle : 1.0;
  limited = ft < 1.0 || fr < 1.0;
  Pose out = Pose::Identity();
  out.translation() = from.translation() + ft * dp;
  out.linear() = qa.slerp(fr, qb).toRotationMatrix();
  return out;
}

// The fraction of tissue pixels in the window x window square around px (clipped to the image).
double tissue_fraction(ImageView<const std::uint8_t> mask, const Eigen::Vector2d& px, int window) {
  const int cu = static_cast<int>(std::lround(px.x())), cv = static_cast<int>(std::lround(px.y())), r = window / 2;
  int n = 0, tissue = 0;
  for (int v = std::max(0, cv - r); v <= std::min(mask.height() - 1, cv + r); ++v) {
    for (int u = std::max(0, cu - r); u <= std::min(mask.width() - 1, cu + r); ++u) {
      ++n;
      tissue += mask.at(u, v) != 0 ? 1 : 0;
    }
  }
  return n > 0 ? static_cast<double>(tissue) / n : 0.0;
}

}  // namespace

std::vector<Waypoint> build_scan_plan(std::span<const Eigen::Vector2d> polyline, ImageView<const float> cloud,
                                      ImageView<const float> normals, const kernels::RectifiedCamera& cam,
                                      const ScanPlanParams& p, ImageView<const std::uint8_t> tissue_mask) {
  if (polyline.empty()) throw std::invalid_argument("scan plan: the polyline has no points");
  if (!(p.spacing_m > 0.0)) throw std::invalid_argument("scan plan: spacing must be > 0");
  if (!normals.same_shape(cloud)) throw std::invalid_argument("scan plan: the normals and the cloud differ in size");
  const bool masked = tissue_mask.width() > 0;
  if (masked && (tissue_mask.width() != cloud.width() || tissue_mask.height() != cloud.height())) {
    throw std::invalid_argument("scan plan: the tissue mask and the cloud differ in size");
  }
  std::vector<Waypoint> vertices;
  for (std::size_t i = 0; i < polyline.size(); ++i) {
    const auto& px = polyline[i];
    const bool inside = px.x() >= 0 && px.y() >= 0 && px.x() < cloud.width() && px.y() < cloud.height();
    const auto point = inside ? kernels::surface_point(cloud, cam, static_cast<float>(px.x()),
                                                       static_cast<float>(px.y()), p.cloud_window, p.min_cloud_points)
                              : std::nullopt;
    const auto n = inside ? normal_at(normals, px.x(), px.y(), p.cloud_window) : std::nullopt;
    if (inside && masked && tissue_fraction(tissue_mask, px, p.mask_window) < p.min_tissue_fraction) {
      throw std::invalid_argument("scan plan: point " + std::to_string(i + 1) + " (" + std::to_string(px.x()) + ", " +
                                  std::to_string(px.y()) +
                                  ") is not on the tissue (the tissue segmentation of the reference image leaves it "
                                  "out): put the polyline on the tissue");
    }
    if (!point || !n) {
      throw std::invalid_argument("scan plan: point " + std::to_string(i + 1) + " (" + std::to_string(px.x()) + ", " +
                                  std::to_string(px.y()) +
                                  ") has no surface point or normal in the reference cloud: put the polyline on the "
                                  "tissue");
    }
    // Cloud normals face the camera; the probe presses along the inward normal.
    vertices.push_back({*point, -*n});
  }
  // Every vertex is a waypoint (the path passes through the points the operator chose); between
  // two vertices, waypoints every spacing_m from the first, the last piece shorter.
  std::vector<Waypoint> plan{vertices.front()};
  for (std::size_t i = 1; i < vertices.size(); ++i) {
    const Vec3 a = vertices[i - 1].p_C0, b = vertices[i].p_C0;
    const double len = (b - a).norm();
    for (int k = 1; static_cast<double>(k) * p.spacing_m < len - 1e-9; ++k) {
      const double f = static_cast<double>(k) * p.spacing_m / len;
      plan.push_back(
          {a + f * (b - a), ((1.0 - f) * vertices[i - 1].inward_C0 + f * vertices[i].inward_C0).normalized()});
    }
    if (len > 1e-9) plan.push_back(vertices[i]);
  }
  return plan;
}

CouplingPress coupling_press(const Waypoint& w, const Vec3& x_C0, double face_width_m, double base_press_m,
                             double max_extra_m, ImageView<const float> cloud, const kernels::RectifiedCamera& cam,
                             ImageView<const std::uint8_t> tissue_mask, int window, int min_points) {
  if (!(face_width_m > 0.0) || !(base_press_m >= 0.0) || !(max_extra_m >= 0.0)) {
    throw std::invalid_argument("coupling press: the face width must be > 0 and the presses >= 0");
  }
  if (cloud.channels() != 3) throw std::invalid_argument("coupling press: the cloud must have 3 channels");
  const bool masked = tissue_mask.width() > 0;
  const Vec3 n = w.inward_C0.normalized();
  Vec3 x = x_C0 - x_C0.dot(n) * n;
  if (x.norm() < 1e-9) x = n.unitOrthogonal();
  x.normalize();
  CouplingPress out;
  const int half = static_cast<int>(std::floor(0.5 * face_width_m / 0.001 + 1e-9));
  const double f = static_cast<double>(cam.f_px);
  // The surface point under the array's point at s: through the camera ray of the point on the face
  // line, then twice corrected along the line so that the surface point lies under s (the ray is
  // oblique: without it a drop d at s is read at s + d tan(ray, normal)).
  auto surface_under = [&](double s) -> std::optional<Vec3> {
    Vec3 q = w.p_C0 + s * x;
    std::optional<Vec3> X;
    for (int it = 0; it < 3; ++it) {
      if (!(q.z() > 0.0)) return std::nullopt;
      const double u = f * q.x() / q.z() + static_cast<double>(cam.cx);
      const double v = f * q.y() / q.z() + static_cast<double>(cam.cy);
      if (!(u >= 0 && v >= 0 && u < cloud.width() && v < cloud.height())) return std::nullopt;
      if (masked && tissue_mask.at(static_cast<int>(u), static_cast<int>(v)) == 0) return std::nullopt;
      X = kernels::surface_point(cloud, cam, static_cast<float>(u), static_cast<float>(v), window, min_points);
      if (!X) return std::nullopt;
      q += (s - (*X - w.p_C0).dot(x)) * x;
    }
    return X;
  };
  for (int i = -half; i <= half; ++i) {
    const auto X = surface_under(0.001 * i);
    if (!X) continue;
    ++out.samples;
    out.drop_m = std::max(out.drop_m, (*X - w.p_C0).dot(n));
  }
  const double need = std::max(0.0, out.drop_m - base_press_m);
  out.clamped = need > max_extra_m;
  out.extra_m = std::min(need, max_extra_m);
  return out;
}

Waypoint plan_target(std::span<const Waypoint> plan, ScanTask task, double t_s, double speed_mps) {
  if (plan.empty()) throw std::invalid_argument("plan_target: empty plan");
  if (task == ScanTask::hold || plan.size() == 1) return plan.front();
  double s = std::max(0.0, t_s) * speed_mps;  // arc length travelled
  for (std::size_t i = 1; i < plan.size(); ++i) {
    const double len = (plan[i].p_C0 - plan[i - 1].p_C0).norm();
    if (s <= len && len > 0.0) {
      const double f = s / len;
      return {plan[i - 1].p_C0 + f * (plan[i].p_C0 - plan[i - 1].p_C0),
              ((1.0 - f) * plan[i - 1].inward_C0 + f * plan[i].inward_C0).normalized(),
              (1.0 - f) * plan[i - 1].extra_press_m + f * plan[i].extra_press_m};
    }
    s -= len;
  }
  return plan.back();
}

Pose carried_goal(const Pose& B_T_E_goal, const Vec3& v_B, std::int64_t goal_ns, std::int64_t now_ns,
                  double max_carry_s) noexcept {
  Pose g = B_T_E_goal;
  g.translation() += v_B * std::clamp(1e-9 * static_cast<double>(now_ns - goal_ns), 0.0, std::max(0.0, max_carry_s));
  return g;
}

PbvsController::PbvsController(const Pose& E_T_M, ProbeGeometry probe, PbvsParams params)
    : E_T_M_(E_T_M), probe_(std::move(probe)), p_(params) {
  if (!E_T_M.matrix().allFinite() || !probe_.M_T_P.matrix().allFinite()) {
    throw std::invalid_argument("PbvsController: E_T_M and the probe geometry must be finite");
  }
  if (!(p_.max_speed_mps > 0.0) || !(p_.max_angular_speed_rps > 0.0) || !std::isfinite(p_.contact_offset_m)) {
    throw std::invalid_argument("PbvsController: the speed limits must be > 0 and the contact offset finite");
  }
  if (!(p_.max_press_m >= p_.contact_offset_m)) {
    throw std::invalid_argument("PbvsController: the press limit must be at least the contact offset");
  }
}

Pose PbvsController::desired_contact(const Waypoint& w, const Pose& T_now_init, const Pose& C_T_P_now) const {
  const Vec3 z = (T_now_init.linear() * w.inward_C0).normalized();
  // Turned about the normal like the probe is now: its x projected onto the plane normal to z.
  Vec3 x = C_T_P_now.linear().col(0);
  x -= x.dot(z) * z;
  if (x.norm() < 1e-6) x = z.unitOrthogonal();
  x.normalize();
  Mat3 R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return make_pose(R, T_now_init * w.p_C0 + w.extra_press_m * z);
}

PbvsOutput PbvsController::step(const Pose& C_T_M, const Pose& B_T_E_at_capture, const Pose& C_T_P_star,
                                const Pose& previous_goal, double dt_s) const {
  PbvsOutput out;
  // Press along the contact frame's z (into the tissue), then the marker pose that puts the face there.
  const Pose pressed = C_T_P_star * make_pose(Mat3::Identity(), Vec3(0, 0, p_.contact_offset_m));
  out.C_T_M_star = pressed * probe_.M_T_P.inverse();
  const Pose M_T_Mstar = C_T_M.inverse() * out.C_T_M_star;  // eq. 2
  out.error_mm = m_to_mm(M_T_Mstar.translation().norm());
  out.error_deg = rad_to_deg(rotation_angle(M_T_Mstar.linear()));
  out.B_T_E_star = B_T_E_at_capture * E_T_M_ * M_T_Mstar * E_T_M_.inverse();  // eq. 4
  const double dt = std::clamp(dt_s, 0.0, 0.1);
  out.B_T_E_goal =
      limited_step(previous_goal, out.B_T_E_star, p_.max_speed_mps * dt, p_.max_angular_speed_rps * dt, out.limited);
  return out;
}

}  // namespace ts::control
