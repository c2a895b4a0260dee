// The scan's vision pipeline in one place, so that `scan` and `replay` run exactly the same code:
// grey conversion, ELAS (robotics preset, disparities 0-128), the organised cloud and normals, the
// tissue tracker, and the marker tracker on the grey left image.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>

#include "ts/control/marker_tracker.hpp"
#include "ts/control/tissue_tracker.hpp"
#include "ts/core/image.hpp"
#include "ts/core/pose.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/stereo/elas.hpp"

namespace ts::app {

inline constexpr const char* kScanElasPreset = "robotics";
inline constexpr int kScanMaxDisparity = 128;

class VisionPipeline {
 public:
  /// camera: the rectified left camera of w x h pairs.
  VisionPipeline(const kernels::RectifiedCamera& camera, int w, int h);

  /// ELAS on a rectified BGR pair, then the cloud (and, with `with_normals`, the normals). Throws
  /// std::runtime_error when ELAS refuses the pair (wrong size).
  void reconstruct(const cv::Mat& left, const cv::Mat& right, bool with_normals = false);
  /// The tracker on the last reconstruction: init (the reference frame) or update.
  [[nodiscard]] control::TissueEstimate init_tissue(const cv::Mat& left);
  [[nodiscard]] control::TissueEstimate update_tissue(const cv::Mat& left);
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
};

}  // namespace ts::app
