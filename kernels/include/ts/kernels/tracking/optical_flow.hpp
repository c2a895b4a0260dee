// Image pyramids and pyramidal Lucas-Kanade optical flow (the tracking module's inner kernels,
// paper Sec. III-D; MedianFlow is built on them in median_flow.hpp).
//
// Pixel coordinates: (x, y) in pixels of level 0, x right, y down, the centre of pixel (i, j) at
// (i, j) (OpenCV's convention, so boxes and points mean the same as in cv::calcOpticalFlowPyrLK).
// Level l halves level l-1 (size ((w + 1) / 2, (h + 1) / 2), OpenCV's pyrDown: 5-tap binomial
// filter, BORDER_REFLECT_101, then every second pixel); a point p of level 0 is at p / 2^l on
// level l. Grey values are in grey levels (0..255), gradients in grey levels per pixel.
//
// Integer parts (pyramid, Scharr gradients) are bit-exact between the reference and every SIMD
// target. Lucas-Kanade and NCC are float: the SIMD paths process one point per lane with the same
// arithmetic as the reference, so they agree to rounding (tests allow 1e-3 px / 1e-4 NCC); the
// same build on the same target is deterministic.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "ts/core/image.hpp"

namespace ts::kernels {

struct Point2f {
  float x = 0.0f;
  float y = 0.0f;
};

/// Largest Lucas-Kanade window side and NCC patch side the kernels accept (pixels, odd).
inline constexpr int kMaxFlowWindow = 15;

/// One pyramid level: the image and its Scharr gradients, each with `border` readable pixels
/// around the image (reflect-101 copies of the image, gradients computed through them), so a
/// window may leave the image by up to border - 1 pixels. Views start at the level's pixel (0, 0).
struct PyramidLevel {
  ImageView<const std::uint8_t> image;
  ImageView<const std::int16_t> grad_x;  ///< Scharr x derivative, 32 x grey levels per pixel
  ImageView<const std::int16_t> grad_y;  ///< Scharr y derivative, 32 x grey levels per pixel
  int border = 0;
};

/// A grey image pyramid with gradients, built once per frame and shared by every ROI and every
/// point. build() allocates only when the frame geometry or the parameters change.
class Pyramid {
 public:
  /// max_levels: levels beyond level 0 (a level is made only while both its sides stay
  /// >= kMinLevelSide). border: readable pixels around every level, in
  /// [kMaxFlowWindow / 2 + 2, kMinLevelSide - 1]. Throws std::invalid_argument otherwise.
  explicit Pyramid(int max_levels = 4, int border = kDefaultBorder);
  static constexpr int kDefaultBorder = 12;
  static constexpr int kMinLevelSide = 16;

  /// Builds from an 8-bit grey frame (1 channel, at least kMinLevelSide on each side; throws
  /// std::invalid_argument otherwise, leaving the pyramid empty). Dispatches to SIMD.
  void build(ImageView<const std::uint8_t> gray);
  /// The scalar reference of build() (same output bit for bit).
  void build_ref(ImageView<const std::uint8_t> gray);

  [[nodiscard]] bool empty() const noexcept { return levels_.empty(); }
  /// Levels actually built (1 + the levels beyond level 0 that fitted).
  [[nodiscard]] int levels() const noexcept { return static_cast<int>(levels_.size()); }
  [[nodiscard]] PyramidLevel level(int l) const;
  [[nodiscard]] int width() const noexcept { return empty() ? 0 : levels_[0].image.width() - 2 * border_; }
  [[nodiscard]] int height() const noexcept { return empty() ? 0 : levels_[0].image.height() - 2 * border_; }

 private:
  struct Storage {
    Image<std::uint8_t> image;  // padded: (w + 2 border) x (h + 2 border)
    Image<std::int16_t> grad_x, grad_y;
  };
  void prepare(int width, int height);
  void build_impl(ImageView<const std::uint8_t> gray, bool reference);

  int max_levels_;
  int border_;
  std::vector<Storage> levels_;
  std::vector<std::uint16_t> row_tmp_;  // one row of the vertical pyrDown pass
};

struct LucasKanadeParams {
  int window = 7;            ///< window side in pixels, odd, 3..kMaxFlowWindow
  int max_level = 3;         ///< coarsest level used (clamped to the pyramids' levels - 1)
  int max_iterations = 20;   ///< Gauss-Newton steps per level
  float epsilon_px = 0.02f;  ///< stop when a step is shorter than this (level pixels)
  /// A point is lost when the smaller eigenvalue of its gradient matrix, divided by the window
  /// area, is below this (grey levels / px)^2: a flat or one-dimensional window. 0.1 is OpenCV's
  /// default minEigThreshold 1e-4 expressed in these units.
  float min_eigen = 0.1f;
};

/// Scratch memory for lucas_kanade() and patch_ncc(): sized once, reused every call.
class FlowWorkspace {
 public:
  FlowWorkspace();
  /// The scratch floats, 64-byte aligned.
  [[nodiscard]] float* data() noexcept;

 private:
  std::vector<float> buffer_;
};

/// Tracks `from` (points of prev, level-0 pixels) into next. `to` receives the positions in next
/// and `ok` 1 for a tracked point, 0 for a lost one (window outside the border at level 0, a flat
/// window, a singular system or a non-finite step); `to` of a lost point is its last estimate.
/// Spans must have equal sizes, prev and next the same level-0 size (std::invalid_argument
/// otherwise). Non-finite inputs give ok = 0. Does not allocate.
void lucas_kanade(const Pyramid& prev, const Pyramid& next, std::span<const Point2f> from, std::span<Point2f> to,
                  std::span<std::uint8_t> ok, const LucasKanadeParams& params, FlowWorkspace& ws);
void lucas_kanade_ref(const Pyramid& prev, const Pyramid& next, std::span<const Point2f> from, std::span<Point2f> to,
                      std::span<std::uint8_t> ok, const LucasKanadeParams& params);

/// Normalised cross-correlation of the patch (side `patch`, odd, 3..kMaxFlowWindow) of `a` around
/// pa[i] and of `b` around pb[i], both sampled bilinearly at sub-pixel positions (level 0 of each
/// pyramid). ncc[i] in [-1, 1]; 0 when either patch is flat or leaves the border, or a point is
/// non-finite. Does not allocate.
void patch_ncc(const Pyramid& a, const Pyramid& b, std::span<const Point2f> pa, std::span<const Point2f> pb, int patch,
               std::span<float> ncc, FlowWorkspace& ws);
void patch_ncc_ref(const Pyramid& a, const Pyramid& b, std::span<const Point2f> pa, std::span<const Point2f> pb,
                   int patch, std::span<float> ncc);

}  // namespace ts::kernels
