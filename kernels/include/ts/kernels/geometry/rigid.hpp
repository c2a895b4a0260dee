// Rigid registration of 3-D point correspondences (paper Sec. III-D, part IV): the Kabsch /
// Umeyama least-squares rotation and translation (no scale) by SVD with the reflection fix, and
// RANSAC over triples of correspondences.
// Frames: dst ~ T * src, i.e. T = T_dst_src; points in metres. Scalar by design: 30 ROI
// correspondences are a few hundred flops, dominated by the 3 x 3 SVD.
#pragma once

#include <cstdint>
#include <optional>
#include <span>

#include "ts/core/pose.hpp"

namespace ts::kernels {

/// Least-squares T with dst_i ~ T src_i over the points whose weight is non-zero (all points when
/// `use` is empty; otherwise use.size() == src.size()). Returns nullopt for fewer than 3 points,
/// (nearly) collinear points (the second singular value of the centred covariance below 1e-12 of
/// the first) or non-finite input.
[[nodiscard]] std::optional<Pose> kabsch(std::span<const Vec3> src, std::span<const Vec3> dst,
                                         std::span<const std::uint8_t> use = {});

/// Most correspondences ransac_rigid() takes (its scratch is on the stack: no allocation).
inline constexpr std::size_t kRansacMaxPoints = 512;

struct RansacRigidParams {
  int max_iterations = 300;            ///< triples tried (all triples when there are fewer)
  double inlier_threshold_m = 1.5e-3;  ///< |T src - dst| below this is an inlier
  int min_inliers = 3;                 ///< fewer inliers than this: no model
  /// A triple whose triangle has an area below this is skipped (degenerate, m^2).
  double min_triangle_area_m2 = 1e-6;
  std::uint64_t seed = 1;  ///< the sampler's seed: same seed and input, same result
};

struct RansacRigidResult {
  bool ok = false;
  Pose T = Pose::Identity();  ///< refined on all inliers (T_dst_src)
  int inliers = 0;
  double rms_m = 0.0;  ///< RMS residual of the inliers after refinement
  int iterations = 0;  ///< hypotheses evaluated
};

/// RANSAC: hypotheses from triples of correspondences (Kabsch on 3), scored by inlier count, ties
/// broken by the lower inlier residual; the best is refined by Kabsch on its inliers, and the
/// inliers re-counted with the refined pose. inlier_mask (size src.size(), or empty) receives 1
/// for inliers. Non-finite correspondences are never inliers. Throws std::invalid_argument when
/// the spans differ in size or there are more than kRansacMaxPoints correspondences.
[[nodiscard]] RansacRigidResult ransac_rigid(std::span<const Vec3> src, std::span<const Vec3> dst,
                                             const RansacRigidParams& params, std::span<std::uint8_t> inlier_mask = {});

}  // namespace ts::kernels
