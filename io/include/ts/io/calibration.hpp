// Stereo calibration files and rectification: the one reader every part of tissue-scan uses.
//
// Formats: OpenCV FileStorage (YAML or XML) with M1, D1, M2, D2 (intrinsics and distortion of the
// left and right cameras), R and T (right camera from left: x_right = R x_left + T), T stored 1x3
// or 3x1, and optionally image_width / image_height. T is in millimetres unless told otherwise
// (the usual unit of OpenCV calibrations); everything returned is in metres.
// Rectification: cv::stereoRectify (zero disparity at infinity, alpha 0: only valid pixels) and
// the undistort-rectify maps, computed once; rectify() remaps a raw pair per frame.
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "ts/kernels/geometry/cloud.hpp"

namespace ts::io {

enum class LengthUnit { mm, m };

struct StereoCalibration {
  cv::Size image_size{0, 0};  ///< from image_width/image_height; 0x0 when the file has none
  cv::Matx33d M1, M2, R;
  cv::Mat D1, D2;      ///< 1xN double distortion (N = 4, 5, 8, 12 or 14)
  cv::Vec3d T_m;       ///< metres
  std::string source;  ///< the file it came from
};

/// Reads a stereo calibration: an OpenCV FileStorage file, or a pair of ROS camera_info YAML files
/// given as "LEFT.yaml,RIGHT.yaml" (camera_matrix, distortion_coefficients, rectification_matrix,
/// projection_matrix of a rectified stereo pair, as ROS's camera_calibration writes them; R and T
/// are recovered from the rectifications and the right projection's baseline, in metres as ROS
/// has them, whatever `t_unit` says). Throws InputError naming the file and the missing or
/// malformed field (and what is expected) on any problem.
[[nodiscard]] StereoCalibration read_stereo_calibration(const std::string& path, LengthUnit t_unit = LengthUnit::mm);

struct Rectification {
  cv::Size size;
  cv::Mat map1x, map1y, map2x, map2y;
  cv::Matx34d P1, P2;
  cv::Matx44d Q;
  kernels::RectifiedCamera camera;  ///< focal length, principal point, baseline of the rectified pair
};

/// Rectification for images of `image_size`. Throws InputError when the calibration was made for
/// another image size (naming both) or describes no usable stereo pair (zero baseline).
[[nodiscard]] Rectification compute_rectification(const StereoCalibration& calib, cv::Size image_size);
/// Remaps a raw pair into the rectified frames (bilinear). Throws InputError on a size mismatch.
void rectify(const Rectification& rect, const cv::Mat& raw_left, const cv::Mat& raw_right, cv::Mat& left,
             cv::Mat& right);

}  // namespace ts::io
