#include "ts/kernels/geometry/rigid.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

#include "ts/core/splitmix.hpp"

namespace ts::kernels {

namespace {

bool finite(const Vec3& v) { return v.allFinite(); }

}  // namespace

std::optional<Pose> kabsch(std::span<const Vec3> src, std::span<const Vec3> dst, std::span<const std::uint8_t> use) {
  if (src.size() != dst.size() || (!use.empty() && use.size() != src.size())) {
    throw std::invalid_argument("kabsch: " + std::to_string(src.size()) + " source points, " +
                                std::to_string(dst.size()) + " destination points and " + std::to_string(use.size()) +
                                " flags");
  }
  Vec3 cs = Vec3::Zero(), cd = Vec3::Zero();
  std::size_t n = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (!use.empty() && use[i] == 0) continue;
    if (!finite(src[i]) || !finite(dst[i])) return std::nullopt;
    cs += src[i];
    cd += dst[i];
    ++n;
  }
  if (n < 3) return std::nullopt;
  cs /= static_cast<double>(n);
  cd /= static_cast<double>(n);
  Mat3 H = Mat3::Zero();
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (!use.empty() && use[i] == 0) continue;
    H += (src[i] - cs) * (dst[i] - cd).transpose();
  }
  const Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3& sv = svd.singularValues();
  if (!(sv(0) > 0.0) || sv(1) < 1e-12 * sv(0)) return std::nullopt;
  // Reflection fix: flip the axis of the smallest singular value when det(V U^T) < 0.
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  const Mat3 R = svd.matrixV() * D * svd.matrixU().transpose();
  return make_pose(R, cd - R * cs);
}

RansacRigidResult ransac_rigid(std::span<const Vec3> src, std::span<const Vec3> dst, const RansacRigidParams& p,
                               std::span<std::uint8_t> inlier_mask) {
  if (src.size() != dst.size() || (!inlier_mask.empty() && inlier_mask.size() != src.size())) {
    throw std::invalid_argument("ransac_rigid: " + std::to_string(src.size()) + " source points, " +
                                std::to_string(dst.size()) + " destination points and a mask of " +
                                std::to_string(inlier_mask.size()));
  }
  RansacRigidResult out;
  for (auto& m : inlier_mask) m = 0;
  if (src.size() > kRansacMaxPoints) {
    throw std::invalid_argument("ransac_rigid: " + std::to_string(src.size()) + " correspondences, at most " +
                                std::to_string(kRansacMaxPoints));
  }
  // Fixed-size scratch: no allocation per call.
  std::array<std::size_t, kRansacMaxPoints> valid{};
  std::size_t n = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (finite(src[i]) && finite(dst[i])) valid[n++] = i;
  }
  if (n < 3 || static_cast<int>(n) < p.min_inliers) return out;
  const double thr2 = p.inlier_threshold_m * p.inlier_threshold_m;
  using Mask = std::array<std::uint8_t, kRansacMaxPoints>;
  auto score = [&](const Pose& T, Mask& mask, double& sum2) {
    int count = 0;
    sum2 = 0.0;
    for (std::size_t i = 0; i < src.size(); ++i) {
      mask[i] = 0;
      if (!finite(src[i]) || !finite(dst[i])) continue;
      const double e2 = (T * src[i] - dst[i]).squaredNorm();
      if (e2 < thr2) {
        mask[i] = 1;
        sum2 += e2;
        ++count;
      }
    }
    return count;
  };
  // Every triple when there are at most max_iterations of them, otherwise random triples.
  const std::size_t all = n * (n - 1) * (n - 2) / 6;
  const bool exhaustive = all <= static_cast<std::size_t>(std::max(p.max_iterations, 0));
  const std::size_t tries = exhaustive ? all : static_cast<std::size_t>(p.max_iterations);
  SplitMix64 rng(p.seed);
  Mask mask{}, best_mask{};
  int best = -1;
  double best_sum2 = 0.0;
  Pose best_T = Pose::Identity();
  std::size_t a = 0, b = 1, c = 2;
  for (std::size_t t = 0; t < tries; ++t) {
    std::size_t i0, i1, i2;
    if (exhaustive) {
      i0 = valid[a], i1 = valid[b], i2 = valid[c];
      if (++c == n) {  // next combination in lexicographic order
        if (++b == n - 1) {
          ++a;
          b = a + 1;
        }
        c = b + 1;
      }
    } else {
      i0 = valid[rng.below(n)];
      do i1 = valid[rng.below(n)];
      while (i1 == i0);
      do i2 = valid[rng.below(n)];
      while (i2 == i0 || i2 == i1);
    }
    const double area = 0.5 * (src[i1] - src[i0]).cross(src[i2] - src[i0]).norm();
    if (area < p.min_triangle_area_m2) continue;
    const Vec3 s3[3] = {src[i0], src[i1], src[i2]};
    const Vec3 d3[3] = {dst[i0], dst[i1], dst[i2]};
    const auto T = kabsch(s3, d3);
    ++out.iterations;
    if (!T) continue;
    double sum2 = 0.0;
    const int count = score(*T, mask, sum2);
    if (count > best || (count == best && sum2 < best_sum2)) {
      best = count;
      best_sum2 = sum2;
      best_T = *T;
      best_mask = mask;
    }
  }
  if (best < p.min_inliers) return out;
  // Refine on the inliers, then re-count with the refined pose (keep the hypothesis if the
  // refinement loses inliers, e.g. on a knife-edge threshold).
  const std::span<const std::uint8_t> best_use(best_mask.data(), src.size());
  if (const auto refined = kabsch(src, dst, best_use)) {
    double sum2 = 0.0;
    const int count = score(*refined, mask, sum2);
    if (count >= best) {
      best = count;
      best_T = *refined;
      best_mask = mask;
      if (const auto again = kabsch(src, dst, best_use)) best_T = *again;
      best_sum2 = 0.0;
      for (std::size_t i = 0; i < src.size(); ++i) {
        if (best_mask[i]) best_sum2 += (best_T * src[i] - dst[i]).squaredNorm();
      }
    }
  }
  if (best < p.min_inliers) return out;
  out.ok = true;
  out.T = best_T;
  out.inliers = best;
  out.rms_m = std::sqrt(best_sum2 / static_cast<double>(best));
  for (std::size_t i = 0; i < inlier_mask.size(); ++i) inlier_mask[i] = best_mask[i];
  return out;
}

}  // namespace ts::kernels
