// The scan's vision pipeline in one place, so that `scan` and `replay` run exactly the same code:
// grey conversion, ELAS (middlebury preset, disparities 0-128), the organised cloud and normals, the
// tissue tracker, and the marker tracker on the grey left image.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>

#include "ts/control/marker_tracker.hpp"
#include "ts/control/tissue_tracker.hpp"
#include "ts/core/image.hpp"
#include "ts/core/pose.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/stereo/elas.hpp"

namespace ts::app {

/// The scan's ELAS preset: middlebury. Its adaptive-mean filter and narrower gap interpolation give
/// smoother depth than robotics, and the tissue tracker's rotation follows the depth: `sim track
/// --seconds 10` medians with robotics / middlebury: free-form 0.50 / 0.30 deg, in-hand 0.71 / 0.43,
/// profile 3 along y 0.61 / 0.36, along z 0.54 / 0.39, along x 0.13 / 0.15 (docs/scan.md). It costs
/// 1-2 ms more per pair.
inline constexpr const char* kScanElasPreset = "middlebury";
inline constexpr int kScanMaxDisparity = 128;

class VisionPipeline {
 public:
  /// camera: the rectified left camera of w x h pairs; preset: the ELAS preset (robotics or
  /// middlebury; a replay uses the recording's).
  VisionPipeline(const kernels::RectifiedCamera& camera, int w, int h, const std::string& preset = kScanElasPreset);

  /// ELAS on a rectified BGR pair, then the cloud (and, with `with_normals`, the normals). Throws
  /// std::runtime_error when ELAS refuses the pair (wrong size).
  void reconstruct(const cv::Mat& left, const cv::Mat& right, bool with_normals = false);
  /// The tracker on the last reconstruction: init (the reference frame) or update.
  [[nodiscard]] control::TissueEstimate init_tissue(const cv::Mat& left);
  [[nodiscard]] control::TissueEstimate update_tissue(const cv::Mat& left);
  /// The tracker's ROI depths refined on the grey pair of the last reconstruction (default), or
  /// taken from the cloud as they are (TissueTrackerParams::refine_depth).
  void set_depth_refinement(bool on) noexcept { refine_depth_ = on; }
  void predict_marker(const Pose& C_T_M) { marker_.predict(C_T_M); }
  [[nodiscard]] control::MarkerEstimate update_marker(const cv::Mat& left, std::int64_t capture_ns);

  [[nodiscard]] const Image<float>& cloud() const noexcept { return cloud_; }
  [[nodiscard]] const Image<float>& normals() const noexcept { return normals_; }
  [[nodiscard]] const control::TissueTracker& tissue() const noexcept { return tissue_; }
  [[nodiscard]] double last_reconstruction_ms() const noexcept { return recon_ms_; }

 private:
  kernels::RectifiedCamera cam_;
  kernels::stereo::Elas elas_;
  Image<std::uint8_t> gl_, gr_;
  Image<float> disparity_, cloud_, normals_;
  cv::Mat grey_;
  control::TissueTracker tissue_;
  control::MarkerTracker marker_;
  double recon_ms_ = 0.0;
  bool refine_depth_ = true;
  [[nodiscard]] control::StereoGray stereo() const noexcept {
    return refine_depth_ ? control::StereoGray{gl_.cview(), gr_.cview()} : control::StereoGray{};
  }
};

}  // namespace ts::app
