// MedianFlow over many boxes on shared pyramids (see ts/kernels/tracking/median_flow.hpp).
#include "ts/kernels/tracking/median_flow.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "ts/kernels/dispatch.hpp"

namespace ts::kernels {

namespace {

// Median of v[0..n) (upper median for even n, as OpenCV's MedianFlow); reorders v.
float median_of(float* v, std::size_t n) {
  std::nth_element(v, v + n / 2, v + n);
  return v[n / 2];
}

bool finite_box(const Box& b) {
  return std::isfinite(b.x) && std::isfinite(b.y) && std::isfinite(b.w) && std::isfinite(b.h) && b.w > 0.0f &&
         b.h > 0.0f;
}

}  // namespace

MedianFlow::MedianFlow(const MedianFlowParams& params, std::size_t boxes) : params_(params) {
  if (params.grid < 2 || params.grid > 20) {
    throw std::invalid_argument("MedianFlow: grid " + std::to_string(params.grid) + " must be in [2, 20]");
  }
  if (params.min_points < 1 || !(params.max_residual_px > 0.0f)) {
    throw std::invalid_argument("MedianFlow: min_points must be >= 1 and max_residual_px > 0");
  }
  if (params.ncc_patch < 3 || params.ncc_patch > kMaxFlowWindow || params.ncc_patch % 2 == 0) {
    throw std::invalid_argument("MedianFlow: ncc_patch " + std::to_string(params.ncc_patch) +
                                " must be odd and in [3, " + std::to_string(kMaxFlowWindow) + "]");
  }
  const auto& lk = params.lk;
  if (lk.window < 3 || lk.window > kMaxFlowWindow || lk.window % 2 == 0 || lk.max_level < 0 || lk.max_iterations < 1 ||
      !(lk.epsilon_px > 0.0f) || !(lk.min_eigen >= 0.0f)) {
    throw std::invalid_argument("MedianFlow: invalid Lucas-Kanade parameters (window odd in [3, " +
                                std::to_string(kMaxFlowWindow) +
                                "], max_level >= 0, max_iterations >= 1, epsilon_px > 0, min_eigen >= 0)");
  }
  reserve(boxes);
}

void MedianFlow::reserve(std::size_t boxes) {
  const auto g2 = static_cast<std::size_t>(params_.grid * params_.grid);
  const std::size_t n = boxes * g2;
  if (p0_.size() >= n) return;
  p0_.resize(n);
  p1_.resize(n);
  pb_.resize(n);
  ok1_.resize(n);
  okb_.resize(n);
  ncc_.resize(n);
  fb_.resize(n);
  tmp_a_.resize(g2);
  tmp_b_.resize(g2);
  keep_.resize(g2);
  pair_.resize(g2 * (g2 - 1) / 2);
}

void MedianFlow::track(const Pyramid& ref, const Pyramid& cur, std::span<const Box> boxes,
                       std::span<MedianFlowResult> out) {
  run(ref, cur, boxes, out, reference_forced());
}
void MedianFlow::track_ref(const Pyramid& ref, const Pyramid& cur, std::span<const Box> boxes,
                           std::span<MedianFlowResult> out) {
  run(ref, cur, boxes, out, true);
}

void MedianFlow::run(const Pyramid& ref, const Pyramid& cur, std::span<const Box> boxes,
                     std::span<MedianFlowResult> out, bool reference) {
  if (boxes.size() != out.size()) {
    throw std::invalid_argument("MedianFlow::track: " + std::to_string(boxes.size()) + " boxes but " +
                                std::to_string(out.size()) + " result slots");
  }
  if (boxes.empty()) return;
  reserve(boxes.size());
  const int g = params_.grid;
  const auto g2 = static_cast<std::size_t>(g * g);
  const std::size_t n = boxes.size() * g2;
  for (std::size_t b = 0; b < boxes.size(); ++b) {
    const Box& box = boxes[b];
    const bool usable = finite_box(box);
    for (int i = 0; i < g; ++i) {
      for (int j = 0; j < g; ++j) {
        Point2f& p = p0_[b * g2 + static_cast<std::size_t>(i * g + j)];
        if (usable) {
          p = {box.x + box.w / static_cast<float>(g) * static_cast<float>(j) + box.w / static_cast<float>(2 * g),
               box.y + box.h / static_cast<float>(g) * static_cast<float>(i) + box.h / static_cast<float>(2 * g)};
        } else {
          p = {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::quiet_NaN()};
        }
      }
    }
  }
  const std::span<const Point2f> p0(p0_.data(), n);
  const std::span<Point2f> p1(p1_.data(), n), pb(pb_.data(), n);
  const std::span<std::uint8_t> ok1(ok1_.data(), n), okb(okb_.data(), n);
  const std::span<float> ncc(ncc_.data(), n);
  if (reference) {
    lucas_kanade_ref(ref, cur, p0, p1, ok1, params_.lk);
    lucas_kanade_ref(cur, ref, p1, pb, okb, params_.lk);
    patch_ncc_ref(ref, cur, p0, p1, params_.ncc_patch, ncc);
  } else {
    lucas_kanade(ref, cur, p0, p1, ok1, params_.lk, ws_);
    lucas_kanade(cur, ref, p1, pb, okb, params_.lk, ws_);
    patch_ncc(ref, cur, p0, p1, params_.ncc_patch, ncc, ws_);
  }
  for (std::size_t b = 0; b < boxes.size(); ++b) {
    MedianFlowResult& r = out[b];
    r = MedianFlowResult{};
    r.box = boxes[b];
    const std::size_t o = b * g2;
    // Forward-backward errors and NCC of the forward-tracked points.
    std::size_t m = 0;
    for (std::size_t k = 0; k < g2; ++k) {
      if (!ok1[o + k]) continue;
      const float ex = pb[o + k].x - p0[o + k].x, ey = pb[o + k].y - p0[o + k].y;
      fb_[o + k] = okb[o + k] ? std::sqrt(ex * ex + ey * ey) : std::numeric_limits<float>::infinity();
      tmp_a_[m] = fb_[o + k];
      tmp_b_[m] = ncc[o + k];
      ++m;
    }
    r.tracked = static_cast<int>(m);
    if (m == 0) continue;
    const float fb_med = median_of(tmp_a_.data(), m);
    const float ncc_med = median_of(tmp_b_.data(), m);
    r.median_fb_px = fb_med;
    std::size_t kept = 0;
    for (std::size_t k = 0; k < g2; ++k) {
      if (ok1[o + k] && fb_[o + k] <= fb_med && ncc[o + k] >= ncc_med) keep_[kept++] = static_cast<int>(k);
    }
    r.kept = static_cast<int>(kept);
    if (kept < static_cast<std::size_t>(params_.min_points)) continue;
    for (std::size_t i = 0; i < kept; ++i) {
      const std::size_t k = o + static_cast<std::size_t>(keep_[i]);
      tmp_a_[i] = p1[k].x - p0[k].x;
      tmp_b_[i] = p1[k].y - p0[k].y;
    }
    const float dx = median_of(tmp_a_.data(), kept);
    const float dy = median_of(tmp_b_.data(), kept);
    std::size_t np = 0;
    for (std::size_t i = 0; i < kept; ++i) {
      const std::size_t ki = o + static_cast<std::size_t>(keep_[i]);
      for (std::size_t j = i + 1; j < kept; ++j) {
        const std::size_t kj = o + static_cast<std::size_t>(keep_[j]);
        const float d0 = std::hypot(p0[ki].x - p0[kj].x, p0[ki].y - p0[kj].y);
        const float d1 = std::hypot(p1[ki].x - p1[kj].x, p1[ki].y - p1[kj].y);
        if (d0 > 0.0f) pair_[np++] = d1 / d0;
      }
    }
    const float scale = np > 0 ? median_of(pair_.data(), np) : 1.0f;
    for (std::size_t i = 0; i < kept; ++i) {
      const std::size_t k = o + static_cast<std::size_t>(keep_[i]);
      tmp_a_[i] = std::hypot(p1[k].x - p0[k].x - dx, p1[k].y - p0[k].y - dy);
    }
    r.residual_px = median_of(tmp_a_.data(), kept);
    r.scale = scale;
    const Box& in = boxes[b];
    const float cx = in.x + 0.5f * in.w + dx, cy = in.y + 0.5f * in.h + dy;
    const Box moved{cx - 0.5f * in.w * scale, cy - 0.5f * in.h * scale, in.w * scale, in.h * scale};
    if (r.residual_px > params_.max_residual_px || !finite_box(moved)) continue;
    r.box = moved;
    r.ok = true;
  }
}

}  // namespace ts::kernels
