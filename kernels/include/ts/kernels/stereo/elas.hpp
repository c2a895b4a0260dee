// ELAS disparity (Geiger, Roser, Urtasun, "Efficient Large-Scale Stereo Matching", ACCV 2010),
// reimplemented from the paper and the algorithm facts in ../shared/research/elas_anchor.md.
//
// Pipeline: Sobel + 16-byte descriptors of both images -> support points on a 5 px lattice (ratio
// test, left/right check, lattice consistency filter, redundancy removal, image corners) ->
// Delaunay triangulation of the support points in both images (project's own, exact predicates)
// -> a disparity plane per triangle and a Gaussian-plus-uniform prior around it -> a candidate
// grid of support disparities -> dense matching inside the triangles -> sub-pixel refinement ->
// left/right consistency -> small-segment removal -> gap interpolation -> adaptive mean
// (robotics) or median (middlebury) filter.
//
// Decisions where libelas has quirks (each one deliberate; see docs/stereo.md):
//  - adaptive mean weights are max(0, 4 - |delta|) as intended (libelas's float "abs mask" makes
//    them 4/2/0); its window is clipped at the image border instead of reading uninitialised memory;
//  - the candidate grid is dilated with clamped borders: no empty top/bottom grid rows, no
//    wrapped columns;
//  - border descriptors are neutral (128) rather than uninitialised; invalid neighbours are left
//    out of the median instead of being sorted in as -10;
//  - a singular triangle plane gives no prior (libelas uses the plane 0, 0, 0);
//  - sub-pixel refinement (not in libelas): a parabola through the pure SAD costs at d-1, d, d+1;
//  - only the left map is returned, so the right map is used for the left/right check only and
//    never post-processed (postprocess_only_left is implied).
// Memory: every buffer is allocated by the constructor for one image size; compute() allocates
// nothing. One thread.
#pragma once

#include <cstdint>
#include <string_view>

#include "ts/core/image.hpp"
#include "ts/core/status.hpp"

namespace ts::kernels::stereo {

/// Value written where there is no disparity estimate.
inline constexpr float kNoDisparity = -1.0f;

enum class ElasPreset : std::uint8_t { robotics, middlebury };
[[nodiscard]] std::string_view to_string(ElasPreset p) noexcept;

struct ElasParams {
  int disp_min = 0;
  int disp_max = 255;  ///< inclusive
  float support_threshold = 0.95f;
  int support_texture = 10;
  int candidate_stepsize = 5;
  int incon_window_size = 5;
  int incon_threshold = 5;
  int incon_min_support = 5;
  bool add_corners = true;
  int grid_size = 20;
  float beta = 0.02f;
  float gamma = 5.0f;
  float sigma = 1.0f;
  float sradius = 3.0f;
  int match_texture = 0;
  int lr_threshold = 2;
  float speckle_sim_threshold = 1.0f;
  int speckle_size = 200;
  int ipol_gap_width = 5000;
  bool filter_median = true;
  bool filter_adaptive_mean = false;
  bool subpixel = true;  ///< parabola refinement of every match
  bool dense = false;    ///< search every disparity at every pixel instead of grid + plane band
};

/// libelas's ROBOTICS and MIDDLEBURY parameter sets (elas_anchor.md section 3), with sub-pixel on.
[[nodiscard]] ElasParams elas_params(ElasPreset preset);

/// What one compute() did, for logs and benchmarks.
struct ElasStats {
  int support_points = 0;
  int triangles_left = 0;
  int triangles_right = 0;
  double density = 0.0;  ///< fraction of pixels with an estimate
  double descriptor_ms = 0, support_ms = 0, triangulation_ms = 0, grid_ms = 0, matching_ms = 0, postprocess_ms = 0,
         filter_ms = 0, total_ms = 0;
};

class Elas {
 public:
  /// Allocates the workspace for width x height images. Throws std::invalid_argument naming the
  /// parameter when the parameters or the size are unusable (size < 16x16, disp range empty or
  /// beyond 1024, step/grid < 1).
  Elas(const ElasParams& params, int width, int height);
  ~Elas();
  Elas(const Elas&) = delete;
  Elas& operator=(const Elas&) = delete;

  /// Left-image disparity of a rectified pair (8-bit grey, the constructor's size). `disparity`
  /// (1-channel float, same size) receives pixels of disparity or kNoDisparity. Throws
  /// std::invalid_argument on mismatched views; returns error (map all kNoDisparity) when the pair
  /// yields fewer than 3 support points (textureless or non-overlapping images).
  [[nodiscard]] Status compute(ImageView<const std::uint8_t> left, ImageView<const std::uint8_t> right,
                               ImageView<float> disparity);
  [[nodiscard]] const ElasStats& stats() const noexcept;
  [[nodiscard]] const ElasParams& params() const noexcept;

 private:
  struct Impl;
  Impl* impl_;
};

}  // namespace ts::kernels::stereo
