// Organised point clouds and surface normals from rectified disparity (paper Sec. III-C).
//
// Frame: the rectified left camera C (x right, y down, z forward), metres. Point of pixel (u, v)
// with disparity d: Z = f B / (d + doffs), X = (u - cx) Z / f, Y = (v - cy) Z / f, where doffs is
// the principal-point offset cx_right - cx_left (0 for zero-disparity rectification). Pixels
// without a disparity (d < 0) or with d + doffs <= 0 get NaN in all three channels.
// Normals: the cross product of the first derivatives along u and v (central differences over
// `step` pixels, one-sided when a neighbour is invalid, NaN when both are), normalised and turned
// towards the camera (n . P < 0).
// Each has a scalar reference and SIMD paths (float: equal within 1e-5 relative to the magnitude).
#pragma once

#include <optional>

#include "ts/core/image.hpp"
#include "ts/core/pose.hpp"

namespace ts::kernels {

struct RectifiedCamera {
  float f_px = 0.0f;
  float cx = 0.0f;
  float cy = 0.0f;
  float baseline_m = 0.0f;
  float doffs = 0.0f;
};

/// disparity: 1 channel; xyz: 3 channels, same size. Throws std::invalid_argument otherwise.
void reproject(ImageView<const float> disparity, const RectifiedCamera& cam, ImageView<float> xyz);
void reproject_ref(ImageView<const float> disparity, const RectifiedCamera& cam, ImageView<float> xyz);

/// xyz and normals: 3 channels, same size; step >= 1.
void normals(ImageView<const float> xyz, int step, ImageView<float> normals);
void normals_ref(ImageView<const float> xyz, int step, ImageView<float> normals);

/// The surface point seen at sub-pixel (u, v), robustly: the median depth of the valid points
/// (finite, z > 0) of the `window` x `window` pixels around (u, v) (the value at the window's centre
/// pixel on a locally planar surface), moved to (u, v) by the median depth slopes along u and v,
/// back-projected through (u, v)'s ray with `cam` (the cloud's x, y must follow it). One missing or
/// wild disparity moves none of the medians. nullopt with fewer than min_points valid points or a
/// non-finite (u, v). Throws std::invalid_argument for a window not odd in [1, 15], min_points < 1
/// or a cloud that is not 3-channel. Scalar: called for a few dozen points per frame.
[[nodiscard]] std::optional<Vec3> surface_point(ImageView<const float> cloud, const RectifiedCamera& cam, float u,
                                                float v, int window, int min_points);

}  // namespace ts::kernels
