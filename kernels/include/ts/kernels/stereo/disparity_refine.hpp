// Sub-pixel disparity at one point by direct image alignment (Lucas-Kanade along the epipolar
// line), for the few points where depth accuracy matters most (the tissue tracker's ROI centres).
//
// ELAS's disparities are integer matches refined by a parabola through three SAD costs; that
// refinement is biased towards whole pixels (pixel locking), so the depth of a surface point
// moving in depth wobbles by up to ~0.1 px (0.16 mm at 65 mm). Here the disparity of the window
// around (u, v) is estimated from the intensities themselves: Gauss-Newton on the zero-mean
// squared difference between the left window and the right image sampled bilinearly at
// x - d(x, y), with d affine over the window (d0 + gu (x - u) + gv (y - v), so that a tilted
// surface is matched at its centre), started from an ELAS disparity.
//
// Frames and units: rectified grey images (the same pair ELAS matched), pixel centres at integer
// coordinates, disparity in pixels (right column = left column - d). Pure, no allocation; never
// throws for content (a failed refinement is std::nullopt with the reason counted by the caller).
#pragma once

#include <cstdint>
#include <optional>

#include "ts/core/image.hpp"

namespace ts::kernels::stereo {

struct DisparityRefineParams {
  int half_window = 7;         ///< window (2 h + 1)^2 around the point; 7: 15 x 15 px
  int max_iterations = 12;     ///< Gauss-Newton steps
  float converged_px = 1e-3f;  ///< stop when the centre disparity moves less than this
  float max_change_px = 1.5f;  ///< refused when it ends farther than this from the start
  /// Refused when the window's mean squared horizontal gradient (grey levels^2 per px^2) is below
  /// this: too little texture along the epipolar line to align.
  float min_gradient2 = 4.0f;
  /// Refused when the aligned windows still differ by more than this RMS (grey levels, after
  /// removing their means): the window straddles an occlusion or a specular highlight.
  float max_rms = 20.0f;
};

struct DisparityRefineResult {
  float disparity = 0.0f;  ///< at (u, v)
  float rms = 0.0f;        ///< zero-mean RMS difference of the aligned windows
  int iterations = 0;
};

/// Refined disparity at (u, v) starting from d0; std::nullopt when the window (or its match)
/// leaves either image, the texture is too weak, the alignment diverges, or the residual is too
/// large. Contract: left and right 1 channel, the same size; finite u, v, d0.
[[nodiscard]] std::optional<DisparityRefineResult> refine_disparity(ImageView<const std::uint8_t> left,
                                                                    ImageView<const std::uint8_t> right, float u,
                                                                    float v, float d0,
                                                                    const DisparityRefineParams& params = {}) noexcept;

}  // namespace ts::kernels::stereo
