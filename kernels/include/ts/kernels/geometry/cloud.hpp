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

#include "ts/core/image.hpp"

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

}  // namespace ts::kernels
