#include "ts/kernels/stereo/disparity_refine.hpp"

#include <Eigen/Dense>
#include <array>
#include <cmath>

namespace ts::kernels::stereo {
namespace {

constexpr int kMaxHalf = 12;
constexpr int kMaxPixels = (2 * kMaxHalf + 1) * (2 * kMaxHalf + 1);

// Bilinear sample at (x, y); the caller keeps [x, x + 1] x [y, y + 1] inside the image.
inline float sample(const ImageView<const std::uint8_t>& im, float x, float y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float fx = x - static_cast<float>(x0), fy = y - static_cast<float>(y0);
  const std::uint8_t* r0 = im.row(y0) + x0;
  const std::uint8_t* r1 = im.row(std::min(y0 + 1, im.height() - 1)) + x0;
  const float top = static_cast<float>(r0[0]) + fx * (static_cast<float>(r0[1]) - static_cast<float>(r0[0]));
  const float bot = static_cast<float>(r1[0]) + fx * (static_cast<float>(r1[1]) - static_cast<float>(r1[0]));
  return top + fy * (bot - top);
}

inline bool inside(const ImageView<const std::uint8_t>& im, float x0, float x1, float y0, float y1) {
  return x0 >= 0.0f && y0 >= 0.0f && x1 < static_cast<float>(im.width() - 1) &&
         y1 < static_cast<float>(im.height() - 1);
}

}  // namespace

std::optional<DisparityRefineResult> refine_disparity(ImageView<const std::uint8_t> left,
                                                      ImageView<const std::uint8_t> right, float u, float v, float d0,
                                                      const DisparityRefineParams& p) noexcept {
  const int h = p.half_window;
  if (h < 1 || h > kMaxHalf || p.max_iterations < 1 || left.channels() != 1 || right.channels() != 1 ||
      left.width() != right.width() || left.height() != right.height() || !std::isfinite(u) || !std::isfinite(v) ||
      !std::isfinite(d0)) {
    return std::nullopt;
  }
  const auto fh = static_cast<float>(h);
  if (!inside(left, u - fh, u + fh, v - fh, v + fh)) return std::nullopt;
  // The left window (zero-mean) and the offsets of its pixels.
  std::array<float, kMaxPixels> lw{}, rw{}, gw{};
  std::array<float, kMaxPixels> oi{}, oj{};
  int n = 0;
  float mean_l = 0.0f;
  for (int j = -h; j <= h; ++j) {
    for (int i = -h; i <= h; ++i) {
      oi[static_cast<std::size_t>(n)] = static_cast<float>(i);
      oj[static_cast<std::size_t>(n)] = static_cast<float>(j);
      lw[static_cast<std::size_t>(n)] = sample(left, u + static_cast<float>(i), v + static_cast<float>(j));
      mean_l += lw[static_cast<std::size_t>(n)];
      ++n;
    }
  }
  mean_l /= static_cast<float>(n);
  for (int k = 0; k < n; ++k) lw[static_cast<std::size_t>(k)] -= mean_l;

  // Parameters: centre disparity and its slopes along u and v.
  float d = d0, gu = 0.0f, gv = 0.0f;
  DisparityRefineResult res;
  for (int it = 0; it < p.max_iterations; ++it) {
    // Right samples at x - d(x, y) and their horizontal gradients (central, half a pixel each way).
    const float reach = std::abs(d) + fh * (std::abs(gu) + std::abs(gv));
    const float xr_lo = u - fh - reach - 1.0f, xr_hi = u + fh + reach + 1.0f;
    if (!inside(right, xr_lo, xr_hi, v - fh, v + fh)) return std::nullopt;
    float mean_r = 0.0f, mean_g = 0.0f, mean_gi = 0.0f, mean_gj = 0.0f;
    for (int k = 0; k < n; ++k) {
      const auto ks = static_cast<std::size_t>(k);
      const float x = u + oi[ks] - (d + gu * oi[ks] + gv * oj[ks]);
      const float y = v + oj[ks];
      rw[ks] = sample(right, x, y);
      gw[ks] = sample(right, x + 0.5f, y) - sample(right, x - 0.5f, y);
      mean_r += rw[ks];
      mean_g += gw[ks];
      mean_gi += gw[ks] * oi[ks];
      mean_gj += gw[ks] * oj[ks];
    }
    const auto fn = static_cast<float>(n);
    mean_r /= fn;
    mean_g /= fn;
    mean_gi /= fn;
    mean_gj /= fn;
    // e = (R - mean R) - (L - mean L); de/dp = -(g [1, i, j] - its mean).
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    double g2 = 0.0, e2 = 0.0;
    for (int k = 0; k < n; ++k) {
      const auto ks = static_cast<std::size_t>(k);
      const double e = static_cast<double>(rw[ks] - mean_r - lw[ks]);
      const Eigen::Vector3d J(static_cast<double>(mean_g - gw[ks]), static_cast<double>(mean_gi - gw[ks] * oi[ks]),
                              static_cast<double>(mean_gj - gw[ks] * oj[ks]));
      A += J * J.transpose();
      b -= J * e;
      g2 += static_cast<double>(gw[ks] * gw[ks]);
      e2 += e * e;
    }
    res.rms = static_cast<float>(std::sqrt(e2 / static_cast<double>(n)));
    if (g2 / static_cast<double>(n) < static_cast<double>(p.min_gradient2)) return std::nullopt;
    const Eigen::Vector3d step = A.ldlt().solve(b);
    if (!step.allFinite()) return std::nullopt;
    d += static_cast<float>(step[0]);
    gu += static_cast<float>(step[1]);
    gv += static_cast<float>(step[2]);
    res.iterations = it + 1;
    if (std::abs(d - d0) > p.max_change_px || std::abs(gu) > 0.5f || std::abs(gv) > 0.5f) {
      return std::nullopt;
    }
    if (std::abs(step[0]) < static_cast<double>(p.converged_px)) break;
  }
  if (res.rms > p.max_rms) return std::nullopt;
  res.disparity = static_cast<float>(d);
  return res;
}

}  // namespace ts::kernels::stereo
