// MedianFlow (Kalal, Mikolajczyk, Matas, "Forward-Backward Error: Automatic Detection of Tracking
// Failures", ICPR 2010) over many boxes at once, on pyramids shared by every box.
//
// For each box: a grid x grid lattice of points (OpenCV's placement: point (i, j) at
// x + w/g * j + w/(2g), y + h/g * i + h/(2g)), tracked forward ref -> cur and back cur -> ref with
// pyramidal Lucas-Kanade; the forward-backward error |p - back(fwd(p))| and the NCC of the patches
// around p (in ref) and fwd(p) (in cur) of every forward-tracked point; the points whose error is
// <= the median error and whose NCC is >= the median NCC are kept. The box moves by the median
// displacement of the kept points and scales by the median ratio of their pairwise distances
// (about its new centre). The box fails when fewer than min_points survive, when the median
// deviation of their displacements from the median displacement exceeds max_residual_px, or when
// the result is not finite.
// Coordinates are level-0 pixels (see optical_flow.hpp). Nothing allocates per call once the
// first call with the largest box count has been made.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "ts/kernels/tracking/optical_flow.hpp"

namespace ts::kernels {

/// An axis-aligned box: top-left corner (x, y) and size (w, h), level-0 pixels.
struct Box {
  float x = 0.0f;
  float y = 0.0f;
  float w = 0.0f;
  float h = 0.0f;
};

struct MedianFlowParams {
  /// Points per side of the lattice. OpenCV uses 10; on the in-vivo frames 8 x 8 measured a lower
  /// median end-point error (0.078 against 0.098 px) at two thirds of the cost (docs/tracking.md).
  int grid = 8;
  /// Lucas-Kanade: a 5 x 5 window on levels 0..4 (reaches displacements of ~60 px, which 0..3 did
  /// not: 81 of 1600 large-warp tracks failed), stopping at 0.05 px steps or 10 iterations.
  LucasKanadeParams lk{5, 4, 10, 0.05f, 0.1f};
  int ncc_patch = 9;              ///< side of the NCC patches, sub-pixel (OpenCV: 30 x 30 at integer positions)
  float max_residual_px = 10.0f;  ///< failure threshold of the median displacement deviation (OpenCV: 10)
  int min_points = 3;             ///< fewer kept points than this fails the box
};

/// Result for one box. When ok is false, box is the input box unchanged.
struct MedianFlowResult {
  Box box{};
  bool ok = false;
  int tracked = 0;            ///< points tracked forward and backward
  int kept = 0;               ///< points passing both median filters
  float median_fb_px = 0.0f;  ///< median forward-backward error of the tracked points
  float residual_px = 0.0f;   ///< median |d_i - median d| of the kept points
  float scale = 1.0f;         ///< median pairwise distance ratio
};

class MedianFlow {
 public:
  /// Throws std::invalid_argument for a grid outside [2, 20], min_points < 1, a non-positive
  /// max_residual_px or invalid Lucas-Kanade / patch parameters. Reserves for `boxes` boxes.
  explicit MedianFlow(const MedianFlowParams& params = {}, std::size_t boxes = 64);

  /// Tracks every box from ref into cur (pyramids of the same frame size). out.size() must equal
  /// boxes.size() (std::invalid_argument otherwise). A box with a non-finite or non-positive size
  /// fails; never throws for image content.
  void track(const Pyramid& ref, const Pyramid& cur, std::span<const Box> boxes, std::span<MedianFlowResult> out);
  /// The same on the scalar reference kernels.
  void track_ref(const Pyramid& ref, const Pyramid& cur, std::span<const Box> boxes, std::span<MedianFlowResult> out);

  [[nodiscard]] const MedianFlowParams& params() const noexcept { return params_; }

 private:
  void run(const Pyramid& ref, const Pyramid& cur, std::span<const Box> boxes, std::span<MedianFlowResult> out,
           bool reference);
  void reserve(std::size_t boxes);

  MedianFlowParams params_;
  FlowWorkspace ws_;
  std::vector<Point2f> p0_, p1_, pb_;
  std::vector<std::uint8_t> ok1_, okb_;
  std::vector<float> ncc_;
  std::vector<float> fb_, tmp_a_, tmp_b_, pair_;
  std::vector<int> keep_;
};

}  // namespace ts::kernels
