#include "vision_pipeline.hpp"

#include <chrono>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "stereo_options.hpp"
#include "ts/io/image_files.hpp"
#include "ts/kernels/color.hpp"

namespace ts::app {

using io::view_of;

VisionPipeline::VisionPipeline(const kernels::RectifiedCamera& camera, int w, int h, const std::string& preset)
    : cam_(camera),
      elas_(elas_params_of(ElasOptions{preset, kScanMaxDisparity}), w, h),
      gl_(w, h),
      gr_(w, h),
      disparity_(w, h),
      cloud_(w, h, 3),
      normals_(w, h, 3),
      tissue_(camera),
      marker_(camera) {}

void VisionPipeline::reconstruct(const cv::Mat& left, const cv::Mat& right, bool with_normals) {
  const auto a = std::chrono::steady_clock::now();
  kernels::bgr_to_gray(view_of(left), gl_.view());
  kernels::bgr_to_gray(view_of(right), gr_.view());
  const Status s = elas_.compute(gl_.cview(), gr_.cview(), disparity_.view());
  if (!s.is_ok()) throw std::runtime_error("ELAS failed: " + std::string(s.reason()));
  kernels::reproject(disparity_.cview(), cam_, cloud_.view());
  if (with_normals) kernels::normals(cloud_.cview(), 2, normals_.view());
  recon_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
}

control::TissueEstimate VisionPipeline::init_tissue(const cv::Mat& left) {
  return tissue_.init(view_of(left), cloud_.cview(), stereo());
}

control::TissueEstimate VisionPipeline::update_tissue(const cv::Mat& left) {
  return tissue_.update(view_of(left), cloud_.cview(), stereo());
}

control::MarkerEstimate VisionPipeline::update_marker(const cv::Mat& left, std::int64_t capture_ns) {
  cv::cvtColor(left, grey_, cv::COLOR_BGR2GRAY);
  return marker_.update(view_of(grey_), capture_ns);
}

}  // namespace ts::app
