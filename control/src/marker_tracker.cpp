#include "ts/control/marker_tracker.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <vector>

namespace ts::control {

namespace {

struct Hole {
  double area;
  cv::Point2d centre;
};

cv::Matx33d camera_matrix(const kernels::RectifiedCamera& c) {
  return {static_cast<double>(c.f_px),
          0.0,
          static_cast<double>(c.cx),
          0.0,
          static_cast<double>(c.f_px),
          static_cast<double>(c.cy),
          0.0,
          0.0,
          1.0};
}

// Darkness-weighted centroid of the pixels of `g` (the search window) in `box` that belong to
// component `id` of `labels` or touch it (a 1-px dilation: the blurred rim), so that dark pixels
// of a neighbouring structure inside the box do not pull the centre.
cv::Point2d weighted_centre(const cv::Mat& g, const cv::Mat& labels, int id, cv::Rect box, double thr) {
  box &= cv::Rect(0, 0, g.cols, g.rows);
  double sw = 0, sx = 0, sy = 0;
  auto near = [&](int x, int y) {
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int u = x + dx, v = y + dy;
        if (u >= 0 && v >= 0 && u < labels.cols && v < labels.rows && labels.at<int>(v, u) == id) return true;
      }
    return false;
  };
  for (int y = box.y; y < box.y + box.height; ++y) {
    const std::uint8_t* row = g.ptr<std::uint8_t>(y);
    for (int x = box.x; x < box.x + box.width; ++x) {
      const double w = thr - row[x];
      if (w <= 0.0 || !near(x, y)) continue;
      sw += w;
      sx += w * x;
      sy += w * y;
    }
  }
  return sw > 0.0 ? cv::Point2d(sx / sw, sy / sw) : cv::Point2d(box.x + 0.5 * box.width, box.y + 0.5 * box.height);
}

// Labels 21 centres as circle (i, j) of the layout; false when they do not form its 3 rows of 7.
// Projective reasoning only (the view may have strong perspective): the rows are the only sets of
// 7 collinear centres in this layout (other lines hold at most 3); the middle row has the other two
// on opposite sides; the direction of x is the ordering whose homography to the layout fits (the
// 180-degree turn of the layout is not a symmetry of it); z towards the camera decides which
// outer row is row 0 (swapping rows 0 and 2 is a mirror symmetry, seen from behind).
bool label(const std::vector<cv::Point2d>& c, const KeyDot& layout, std::array<cv::Point2d, KeyDot::kCircles>& out) {
  const int n = static_cast<int>(c.size());
  std::vector<double> nn(static_cast<std::size_t>(n), 1e300);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b)
      if (a != b)
        nn[static_cast<std::size_t>(a)] = std::min(
            nn[static_cast<std::size_t>(a)], cv::norm(c[static_cast<std::size_t>(a)] - c[static_cast<std::size_t>(b)]));
  std::nth_element(nn.begin(), nn.begin() + n / 2, nn.end());
  const double tol = std::max(0.75, 0.12 * nn[static_cast<std::size_t>(n / 2)]);
  // Sets of exactly 7 collinear centres, as bit masks.
  std::vector<std::uint32_t> rows;
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      const cv::Point2d d = c[static_cast<std::size_t>(b)] - c[static_cast<std::size_t>(a)];
      const double len = cv::norm(d);
      if (len <= 0.0) continue;
      std::uint32_t mask = 0;
      int count = 0;
      for (int k = 0; k < n; ++k) {
        const cv::Point2d e = c[static_cast<std::size_t>(k)] - c[static_cast<std::size_t>(a)];
        if (std::abs(d.x * e.y - d.y * e.x) / len < tol) mask |= 1u << k, ++count;
      }
      if (count == KeyDot::kCols && std::find(rows.begin(), rows.end(), mask) == rows.end()) rows.push_back(mask);
    }
  }
  // Three disjoint rows covering all 21.
  std::array<std::uint32_t, 3> pick{};
  bool found = false;
  for (std::size_t x = 0; x < rows.size() && !found; ++x)
    for (std::size_t y = x + 1; y < rows.size() && !found; ++y)
      for (std::size_t z = y + 1; z < rows.size() && !found; ++z)
        if ((rows[x] | rows[y] | rows[z]) == (1u << n) - 1 && !(rows[x] & rows[y]) && !(rows[x] & rows[z]) &&
            !(rows[y] & rows[z])) {
          pick = {rows[x], rows[y], rows[z]};
          found = true;
        }
  if (!found) return false;
  auto members = [&](std::uint32_t m) {
    std::vector<cv::Point2d> v;
    for (int k = 0; k < n; ++k)
      if (m & (1u << k)) v.push_back(c[static_cast<std::size_t>(k)]);
    return v;
  };
  auto mean = [](const std::vector<cv::Point2d>& v) {
    cv::Point2d s(0, 0);
    for (const auto& p : v) s += p;
    return s * (1.0 / static_cast<double>(v.size()));
  };
  std::array<std::vector<cv::Point2d>, 3> r{members(pick[0]), members(pick[1]), members(pick[2])};
  // The middle row: the other two rows' centres lie on opposite sides of its line.
  int middle = -1;
  for (int m = 0; m < 3 && middle < 0; ++m) {
    const auto& row = r[static_cast<std::size_t>(m)];
    auto ends =
        std::minmax_element(row.begin(), row.end(), [](const auto& p, const auto& q) { return p.x + p.y < q.x + q.y; });
    const cv::Point2d d = *ends.second - *ends.first, o = mean(row);
    double side[2];
    int t = 0;
    for (int k = 0; k < 3; ++k) {
      if (k == m) continue;
      const cv::Point2d e = mean(r[static_cast<std::size_t>(k)]) - o;
      side[t++] = d.x * e.y - d.y * e.x;
    }
    if (side[0] * side[1] < 0.0) middle = m;
  }
  if (middle < 0) return false;
  std::swap(r[1], r[static_cast<std::size_t>(middle)]);
  // Order every row along the middle row's direction.
  cv::Point2d dir = r[1].back() - r[1].front();
  {
    double best = -1.0;  // the two members farthest apart give the direction
    for (const auto& p : r[1])
      for (const auto& q : r[1])
        if (cv::norm(q - p) > best) best = cv::norm(q - p), dir = q - p;
  }
  for (auto& row : r)
    std::sort(row.begin(), row.end(), [&](const auto& p, const auto& q) { return p.dot(dir) < q.dot(dir); });
  // x along +dir or -dir: the ordering whose homography to the layout fits.
  std::vector<cv::Point2d> plane, img_fwd, img_rev;
  for (int i = 0; i < KeyDot::kRows; ++i) {
    for (int j = 0; j < KeyDot::kCols; ++j) {
      const Vec3 q = layout.circle(i, j);
      plane.emplace_back(q.x(), q.y());
      img_fwd.push_back(r[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)]);
      img_rev.push_back(r[static_cast<std::size_t>(i)][static_cast<std::size_t>(KeyDot::kCols - 1 - j)]);
    }
  }
  auto residual = [&](const std::vector<cv::Point2d>& img) {
    const cv::Mat H = cv::findHomography(plane, img, 0);
    if (H.empty()) return 1e300;
    std::vector<cv::Point2d> proj;
    cv::perspectiveTransform(plane, proj, H);
    double se = 0.0;
    for (std::size_t k = 0; k < proj.size(); ++k) se += (proj[k] - img[k]).dot(proj[k] - img[k]);
    return se;
  };
  const bool reversed = residual(img_rev) < residual(img_fwd);
  if (reversed) {
    for (auto& row : r) std::reverse(row.begin(), row.end());
  }
  // z towards the camera: y_M = z_M x x_M appears rotated -90 degrees from x_M on screen, so the
  // image cross product of x and (row 0 -> row 2) is negative.
  const cv::Point2d ex = r[1].back() - r[1].front();
  const cv::Point2d v = mean(r[2]) - mean(r[0]);
  if (ex.x * v.y - ex.y * v.x > 0.0) std::swap(r[0], r[2]);
  for (int i = 0; i < KeyDot::kRows; ++i)
    for (int j = 0; j < KeyDot::kCols; ++j)
      out[static_cast<std::size_t>(i * KeyDot::kCols + j)] =
          r[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
  return true;
}

}  // namespace

MarkerTracker::MarkerTracker(const kernels::RectifiedCamera& camera, MarkerTrackerParams params)
    : cam_(camera), p_(params) {
  if (!(camera.f_px > 0.0f)) throw std::invalid_argument("MarkerTracker: the camera's focal length must be > 0");
  if (p_.search_margin_px < 0 || p_.min_hole_area_px < 1 || p_.max_hole_area_px <= p_.min_hole_area_px ||
      !(p_.min_fill_ratio > 0.0 && p_.min_fill_ratio < 1.0) || !(p_.max_area_ratio > 1.0) ||
      !(p_.max_reprojection_px > 0.0) || !(p_.layout.spacing_m > 0.0) || p_.min_partial_circles < 6) {
    throw std::invalid_argument(
        "MarkerTracker: search_margin_px >= 0, 1 <= min_hole_area_px < max_hole_area_px, min_fill_ratio in (0, 1), "
        "max_area_ratio > 1, max_reprojection_px > 0, a positive circle spacing and min_partial_circles >= 6 are "
        "required");
  }
}

MarkerEstimate MarkerTracker::update(ImageView<const std::uint8_t> gray, std::int64_t capture_ns) {
  const auto t0 = std::chrono::steady_clock::now();
  MarkerEstimate e;
  e.capture_ns = capture_ns;
  auto done = [&]() -> MarkerEstimate& {
    e.step_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return e;
  };
  if (gray.empty() || gray.channels() != 1 || gray.width() < 16 || gray.height() < 16) {
    e.reason = "the image is empty, too small or not 1-channel grey";
    have_last_ = false;
    return done();
  }
  if (have_last_) {
    // The plate projected with the last pose, plus the margin.
    const auto pl = p_.layout.plate();
    std::vector<cv::Point3d> corners{{pl[0], pl[2], 0}, {pl[1], pl[2], 0}, {pl[1], pl[3], 0}, {pl[0], pl[3], 0}};
    double u0 = 1e9, v0 = 1e9, u1 = -1e9, v1 = -1e9;
    bool in_front = true;
    for (const auto& q : corners) {
      const Vec3 pc = last_ * Vec3(q.x, q.y, q.z);
      in_front = in_front && pc.z() > 0.0;
      const double u = static_cast<double>(cam_.f_px) * pc.x() / pc.z() + static_cast<double>(cam_.cx);
      const double v = static_cast<double>(cam_.f_px) * pc.y() / pc.z() + static_cast<double>(cam_.cy);
      u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    }
    const int m = p_.search_margin_px;
    const int x0 = std::max(0, static_cast<int>(std::floor(u0)) - m),
              y0 = std::max(0, static_cast<int>(std::floor(v0)) - m);
    const int x1 = std::min(gray.width(), static_cast<int>(std::ceil(u1)) + m);
    const int y1 = std::min(gray.height(), static_cast<int>(std::ceil(v1)) + m);
    if (in_front && x1 - x0 >= 16 && y1 - y0 >= 16 && detect(gray, x0, y0, x1 - x0, y1 - y0, e)) {
      e.windowed = true;
      return done();
    }
  }
  if (!detect(gray, 0, 0, gray.width(), gray.height(), e)) {
    have_last_ = false;
    return done();
  }
  return done();
}

bool MarkerTracker::detect(ImageView<const std::uint8_t> gray, int x0, int y0, int w, int h, MarkerEstimate& out) {
  const cv::Mat full(gray.height(), gray.width(), CV_8UC1, const_cast<std::uint8_t*>(gray.data()),
                     static_cast<std::size_t>(gray.stride_bytes()));
  const cv::Mat g = full(cv::Rect(x0, y0, w, h));
  // Dark blobs: Otsu split of the window, opened with a 3 x 3 square so that a thin dark line
  // (a vessel, a shadow edge) touching a circle does not join it to the outside.
  cv::Mat dark;
  const double thr = cv::threshold(g, dark, 0, 255, cv::THRESH_BINARY_INV | cv::THRESH_OTSU);
  cv::morphologyEx(dark, dark, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(dark, labels, stats, centroids, 8, CV_32S);
  std::vector<Hole> blobs;
  for (int k = 1; k < n; ++k) {
    const int area = stats.at<int>(k, cv::CC_STAT_AREA);
    const cv::Rect box(stats.at<int>(k, cv::CC_STAT_LEFT), stats.at<int>(k, cv::CC_STAT_TOP),
                       stats.at<int>(k, cv::CC_STAT_WIDTH), stats.at<int>(k, cv::CC_STAT_HEIGHT));
    if (area < p_.min_hole_area_px || area > p_.max_hole_area_px) continue;
    if (static_cast<double>(area) / static_cast<double>(box.area()) < p_.min_fill_ratio) continue;
    if (std::max(box.width, box.height) > 5 * std::min(box.width, box.height)) continue;
    // A circle of the plate is surrounded by white: most of a 2-px ring around its box is bright.
    const cv::Rect ring = cv::Rect(box.x - 2, box.y - 2, box.width + 4, box.height + 4) & cv::Rect(0, 0, w, h);
    int bright = 0, total = 0;
    for (int y = ring.y; y < ring.y + ring.height; ++y) {
      for (int x = ring.x; x < ring.x + ring.width; ++x) {
        if (box.contains({x, y})) continue;
        ++total;
        bright += g.at<std::uint8_t>(y, x) > thr ? 1 : 0;
      }
    }
    if (total == 0 || bright < 3 * total / 4) continue;
    blobs.push_back({static_cast<double>(area), weighted_centre(g, labels, k, ring, thr) + cv::Point2d(x0, y0)});
  }
  // Group blobs of similar size that lie within a few diameters of each other (the plate's
  // circles are ~2 sqrt(area) apart diagonally and up to ~4 sqrt(area) along a foreshortened row).
  const std::size_t nb = blobs.size();
  std::vector<int> group(nb, -1);
  int groups = 0;
  for (std::size_t s0 = 0; s0 < nb; ++s0) {
    if (group[s0] >= 0) continue;
    std::vector<std::size_t> stack{s0};
    group[s0] = groups;
    while (!stack.empty()) {
      const std::size_t a = stack.back();
      stack.pop_back();
      for (std::size_t b = 0; b < nb; ++b) {
        if (group[b] >= 0) continue;
        const double big = std::max(blobs[a].area, blobs[b].area), small = std::min(blobs[a].area, blobs[b].area);
        if (big > small * p_.max_area_ratio) continue;
        if (cv::norm(blobs[a].centre - blobs[b].centre) > 4.5 * std::sqrt(big)) continue;
        group[b] = groups;
        stack.push_back(b);
      }
    }
    ++groups;
  }
  out.reason = "no group of 21 circle-like dark blobs on white (marker hidden, partly hidden or out of view)";
  int largest_partial = -1;
  std::size_t largest_size = 0;
  for (int gi = 0; gi < groups; ++gi) {
    std::vector<cv::Point2d> centres;
    for (std::size_t k = 0; k < nb; ++k) {
      if (group[k] == gi) centres.push_back(blobs[k].centre);
    }
    if (centres.size() < static_cast<std::size_t>(KeyDot::kCircles)) {
      if (centres.size() >= 12) out.reason = "only " + std::to_string(centres.size()) + " of the 21 circles found";
      if (centres.size() > largest_size) largest_size = centres.size(), largest_partial = gi;
      continue;
    }
    // Extra blobs (dark tissue spots beside the plate): beyond 2, drop the most isolated; then
    // try every way of leaving out the remaining extras and keep the labelling whose pose
    // reprojects best.
    while (centres.size() > static_cast<std::size_t>(KeyDot::kCircles) + 2 &&
           centres.size() <= static_cast<std::size_t>(KeyDot::kCircles) + 8) {
      std::size_t worst = 0;
      double worst_d = -1.0;
      for (std::size_t a = 0; a < centres.size(); ++a) {
        double nn = 1e300;
        for (std::size_t b = 0; b < centres.size(); ++b) {
          if (a != b) nn = std::min(nn, cv::norm(centres[a] - centres[b]));
        }
        if (nn > worst_d) worst_d = nn, worst = a;
      }
      centres.erase(centres.begin() + static_cast<std::ptrdiff_t>(worst));
    }
    const std::size_t nc = centres.size();
    if (nc > static_cast<std::size_t>(KeyDot::kCircles) + 2) {
      out.reason = "a group of " + std::to_string(nc) + " circle-like blobs, too many for one plate";
      continue;
    }
    PlateFit best;
    std::vector<cv::Point2d> subset;
    const std::size_t extra = nc - static_cast<std::size_t>(KeyDot::kCircles);
    for (std::size_t skip_a = 0; skip_a < (extra >= 1 ? nc : 1); ++skip_a) {
      for (std::size_t skip_b = (extra >= 2 ? skip_a + 1 : 0); skip_b < (extra >= 2 ? nc : 1); ++skip_b) {
        subset.clear();
        for (std::size_t k = 0; k < nc; ++k) {
          if ((extra >= 1 && k == skip_a) || (extra >= 2 && k == skip_b)) continue;
          subset.push_back(centres[k]);
        }
        PlateFit f = fit_plate(subset);
        if (f.ok && (!best.ok || f.rms < best.rms)) best = f;
        if (!f.ok && !best.ok) out.reason = f.reason;
      }
    }
    if (!best.ok) continue;
    out.found = true;
    out.reason.clear();
    out.C_T_M = best.C_T_M;
    out.reprojection_rms_px = best.rms;
    out.circles_used = best.used;
    for (std::size_t k = 0; k < best.img.size(); ++k) {
      out.centres[k] = {static_cast<float>(best.img[k].x), static_cast<float>(best.img[k].y)};
    }
    last_ = out.C_T_M;
    have_last_ = true;
    return true;
  }
  if (have_last_ && largest_partial >= 0 && static_cast<int>(largest_size) >= p_.min_partial_circles &&
      p_.min_partial_circles < KeyDot::kCircles) {
    std::vector<cv::Point2d> centres;
    for (std::size_t k = 0; k < nb; ++k) {
      if (group[k] == largest_partial) centres.push_back(blobs[k].centre);
    }
    const PlateFit f = fit_partial(centres);
    if (!f.ok) {
      out.reason += "; tracking the visible ones: " + f.reason;
      return false;
    }
    out.found = true;
    out.reason.clear();
    out.C_T_M = f.C_T_M;
    out.reprojection_rms_px = f.rms;
    out.circles_used = f.used;
    for (std::size_t k = 0; k < f.img.size(); ++k) {
      out.centres[k] = {static_cast<float>(f.img[k].x), static_cast<float>(f.img[k].y)};
    }
    last_ = out.C_T_M;
    return true;
  }
  return false;
}

bool MarkerTracker::solve_checked(std::vector<cv::Point3d> obj, std::vector<cv::Point2d> img, cv::Mat& rvec,
                                  cv::Mat& tvec, int min_kept, PlateFit& f) const {
  const cv::Matx33d K = camera_matrix(cam_);
  // One robust pass: a centre pulled by a dark neighbour (the shaft, the plate's edge, what hides
  // the rest) reprojects far worse than the others; up to 4 reprojecting worse than
  // max(0.5 px, 4 x the median) are left out (keeping at least min_kept) and the pose solved again.
  std::vector<cv::Point2d> proj;
  cv::projectPoints(obj, rvec, tvec, K, cv::noArray(), proj);
  std::vector<double> res(proj.size());
  for (std::size_t k = 0; k < proj.size(); ++k) res[k] = cv::norm(proj[k] - img[k]);
  std::vector<double> sorted = res;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
  const double cut = std::max(0.5, 4.0 * sorted[sorted.size() / 2]);
  std::vector<cv::Point3d> obj_in;
  std::vector<cv::Point2d> img_in;
  for (std::size_t k = 0; k < res.size(); ++k) {
    if (res[k] <= cut) obj_in.push_back(obj[k]), img_in.push_back(img[k]);
  }
  if (img_in.size() < res.size() && img_in.size() + 4 >= res.size() && static_cast<int>(img_in.size()) >= min_kept) {
    obj = std::move(obj_in);
    img = std::move(img_in);
    cv::solvePnP(obj, img, K, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
    cv::solvePnPRefineLM(obj, img, K, cv::noArray(), rvec, tvec);
  }
  f.used = static_cast<int>(img.size());
  cv::projectPoints(obj, rvec, tvec, K, cv::noArray(), proj);
  double se = 0.0;
  for (std::size_t k = 0; k < proj.size(); ++k) {
    const cv::Point2d d = proj[k] - img[k];
    se += d.dot(d);
  }
  f.rms = std::sqrt(se / static_cast<double>(proj.size()));
  cv::Matx33d Rcv;
  cv::Rodrigues(rvec, Rcv);
  Mat3 R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = Rcv(r, c);
  const Vec3 t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  if (!(f.rms <= p_.max_reprojection_px) || !R.allFinite() || !t.allFinite()) {
    f.reason = "the pose's reprojection error is " + std::to_string(f.rms) + " px (limit " +
               std::to_string(p_.max_reprojection_px) + ")";
    return false;
  }
  if (!(R.col(2).dot(-t) > 0.0)) {
    f.reason = "the plate faces away from the camera";
    return false;
  }
  f.ok = true;
  f.C_T_M = make_pose(R, t);
  return true;
}

MarkerTracker::PlateFit MarkerTracker::fit_partial(const std::vector<cv::Point2d>& centres) const {
  PlateFit f;
  const cv::Matx33d K = camera_matrix(cam_);
  std::vector<cv::Point3d> model;
  for (int i = 0; i < KeyDot::kRows; ++i) {
    for (int j = 0; j < KeyDot::kCols; ++j) {
      const Vec3 q = p_.layout.circle(i, j);
      model.emplace_back(q.x(), q.y(), q.z());
    }
  }
  cv::Matx33d R0;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R0(r, c) = last_.linear()(r, c);
  cv::Mat rvec,
      tvec = (cv::Mat_<double>(3, 1) << last_.translation().x(), last_.translation().y(), last_.translation().z());
  cv::Rodrigues(R0, rvec);
  std::vector<cv::Point2d> proj;
  cv::projectPoints(model, rvec, tvec, K, cv::noArray(), proj);
  double spacing = 1e300;
  for (std::size_t a = 0; a < proj.size(); ++a)
    for (std::size_t b = a + 1; b < proj.size(); ++b) spacing = std::min(spacing, cv::norm(proj[a] - proj[b]));
  const double gate = spacing / 3.0;
  // Nearest projected circle per centre, unique both ways.
  std::vector<int> owner(proj.size(), -1);
  std::vector<double> best(proj.size(), gate);
  for (std::size_t c = 0; c < centres.size(); ++c) {
    std::size_t nearest = 0;
    double d = 1e300;
    for (std::size_t k = 0; k < proj.size(); ++k) {
      const double dk = cv::norm(centres[c] - proj[k]);
      if (dk < d) d = dk, nearest = k;
    }
    if (d < best[nearest]) best[nearest] = d, owner[nearest] = static_cast<int>(c);
  }
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  std::array<int, KeyDot::kRows> per_row{};
  for (std::size_t k = 0; k < proj.size(); ++k) {
    if (owner[k] < 0) continue;
    obj.push_back(model[k]);
    img.push_back(centres[static_cast<std::size_t>(owner[k])]);
    ++per_row[k / KeyDot::kCols];
  }
  const int rows_seen = (per_row[0] > 0) + (per_row[1] > 0) + (per_row[2] > 0);
  if (static_cast<int>(img.size()) < p_.min_partial_circles || rows_seen < 2) {
    f.reason = std::to_string(img.size()) + " circles match the last pose's projection on " +
               std::to_string(rows_seen) + " rows (need " + std::to_string(p_.min_partial_circles) + " on 2)";
    return f;
  }
  cv::solvePnP(obj, img, K, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
  cv::solvePnPRefineLM(obj, img, K, cv::noArray(), rvec, tvec);
  if (!solve_checked(obj, img, rvec, tvec, p_.min_partial_circles, f)) return f;
  // Every circle's image position under the new pose (the hidden ones projected).
  cv::projectPoints(model, rvec, tvec, K, cv::noArray(), f.img);
  return f;
}

MarkerTracker::PlateFit MarkerTracker::fit_plate(const std::vector<cv::Point2d>& centres) const {
  PlateFit f;
  std::array<cv::Point2d, KeyDot::kCircles> labelled;
  if (!label(centres, p_.layout, labelled)) {
    f.reason = "21 blobs that do not form 3 rows of 7";
    return f;
  }
  std::vector<cv::Point3d> obj;
  f.img.assign(labelled.begin(), labelled.end());
  for (int i = 0; i < KeyDot::kRows; ++i) {
    for (int j = 0; j < KeyDot::kCols; ++j) {
      const Vec3 q = p_.layout.circle(i, j);
      obj.emplace_back(q.x(), q.y(), q.z());
    }
  }
  const cv::Matx33d K = camera_matrix(cam_);
  cv::Mat rvec, tvec;
  if (!cv::solvePnP(obj, f.img, K, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE)) {
    f.reason = "PnP failed on the 21 circles";
    return f;
  }
  cv::solvePnPRefineLM(obj, f.img, K, cv::noArray(), rvec, tvec);
  solve_checked(obj, f.img, rvec, tvec, 0, f);
  return f;
}

}  // namespace ts::control
