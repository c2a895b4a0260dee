#include "ts/io/calibration.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "file_storage.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {
namespace {

cv::Mat read_matrix(const cv::FileStorage& fs, const std::string& path, const char* name, int rows, int cols,
                    const char* expect) {
  return read_storage_matrix(fs, "calibration", path, name, rows, cols, expect);
}

}  // namespace

StereoCalibration read_stereo_calibration(const std::string& path, LengthUnit t_unit) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) {
      throw InputError("cannot open calibration '" + path + "' (missing, or not OpenCV FileStorage YAML/XML)");
    }
  } catch (const cv::Exception& e) {
    throw InputError("cannot parse calibration '" + path + "': " + e.what());
  }
  StereoCalibration c;
  c.source = path;
  c.M1 = cv::Matx33d(read_matrix(fs, path, "M1", 3, 3, "the 3x3 left camera matrix"));
  c.M2 = cv::Matx33d(read_matrix(fs, path, "M2", 3, 3, "the 3x3 right camera matrix"));
  c.R = cv::Matx33d(read_matrix(fs, path, "R", 3, 3, "the 3x3 rotation of the right camera"));
  c.D1 = read_matrix(fs, path, "D1", 0, 0, "1xN left distortion coefficients").reshape(1, 1);
  c.D2 = read_matrix(fs, path, "D2", 0, 0, "1xN right distortion coefficients").reshape(1, 1);
  for (const auto* d : {&c.D1, &c.D2}) {
    const int n = d->cols;
    if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14) {
      throw InputError("calibration '" + path + "': distortion has " + std::to_string(n) +
                       " coefficients, expected 4, 5, 8, 12 or 14");
    }
  }
  const cv::Mat T = read_matrix(fs, path, "T", 0, 0, "the translation, 1x3 or 3x1");
  if (T.total() != 3) {
    throw InputError("calibration '" + path + "': field 'T' has " + std::to_string(T.total()) +
                     " values, expected 3 (1x3 or 3x1)");
  }
  const double scale = t_unit == LengthUnit::mm ? 1e-3 : 1.0;
  c.T_m = cv::Vec3d(T.at<double>(0) * scale, T.at<double>(1) * scale, T.at<double>(2) * scale);
  const cv::FileNode w = fs["image_width"], h = fs["image_height"];
  if (!w.empty() && !h.empty()) {
    c.image_size = cv::Size(static_cast<int>(w), static_cast<int>(h));
  }
  const cv::Matx33d RtR = c.R.t() * c.R;
  if (cv::norm(RtR - cv::Matx33d::eye()) > 1e-3 || cv::determinant(c.R) < 0.99) {
    throw InputError("calibration '" + path + "': R is not a rotation matrix");
  }
  return c;
}

Rectification compute_rectification(const StereoCalibration& c, cv::Size image_size) {
  if (c.image_size.width > 0 && c.image_size != image_size) {
    throw InputError("calibration '" + c.source + "' was made for " + std::to_string(c.image_size.width) + "x" +
                     std::to_string(c.image_size.height) + " images but the frames are " +
                     std::to_string(image_size.width) + "x" + std::to_string(image_size.height) +
                     " (use the calibration of this resolution)");
  }
  if (cv::norm(c.T_m) < 1e-6) {
    throw InputError("calibration '" + c.source + "': the baseline |T| is zero, not a stereo pair");
  }
  Rectification r;
  r.size = image_size;
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(cv::Mat(c.M1), c.D1, cv::Mat(c.M2), c.D2, image_size, cv::Mat(c.R), cv::Mat(c.T_m), R1, R2, P1, P2,
                    Q, cv::CALIB_ZERO_DISPARITY, 0.0, image_size);
  cv::initUndistortRectifyMap(cv::Mat(c.M1), c.D1, R1, P1, image_size, CV_32FC1, r.map1x, r.map1y);
  cv::initUndistortRectifyMap(cv::Mat(c.M2), c.D2, R2, P2, image_size, CV_32FC1, r.map2x, r.map2y);
  r.P1 = cv::Matx34d(P1);
  r.P2 = cv::Matx34d(P2);
  r.Q = cv::Matx44d(Q);
  if (std::abs(r.P2(1, 3)) > 1e-9 * std::abs(r.P2(0, 3))) {
    throw InputError("calibration '" + c.source +
                     "': the cameras are stacked vertically; tissue-scan expects a "
                     "horizontal (left/right) pair");
  }
  r.camera.f_px = static_cast<float>(r.P1(0, 0));
  r.camera.cx = static_cast<float>(r.P1(0, 2));
  r.camera.cy = static_cast<float>(r.P1(1, 2));
  r.camera.baseline_m = static_cast<float>(-r.P2(0, 3) / r.P2(0, 0));
  r.camera.doffs = static_cast<float>(r.P2(0, 2) - r.P1(0, 2));
  return r;
}

void rectify(const Rectification& rect, const cv::Mat& raw_left, const cv::Mat& raw_right, cv::Mat& left,
             cv::Mat& right) {
  if (raw_left.size() != rect.size || raw_right.size() != rect.size) {
    throw InputError("rectify: the frames are " + std::to_string(raw_left.cols) + "x" + std::to_string(raw_left.rows) +
                     " and " + std::to_string(raw_right.cols) + "x" + std::to_string(raw_right.rows) +
                     " but the rectification is for " + std::to_string(rect.size.width) + "x" +
                     std::to_string(rect.size.height));
  }
  cv::remap(raw_left, left, rect.map1x, rect.map1y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::remap(raw_right, right, rect.map2x, rect.map2y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
}

}  // namespace ts::io
