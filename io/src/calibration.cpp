#include "ts/io/calibration.hpp"

#include <cmath>
#include <fstream>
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

/// One ROS camera_info YAML file (camera_calibration_parsers' layout).
struct CameraInfoFile {
  cv::Size size;
  cv::Matx33d K, R;
  cv::Matx34d P;
  cv::Mat D;
};

/// A camera_info `rows`/`cols`/`data` block as a rows x cols CV_64F matrix.
cv::Mat read_ros_matrix(const cv::FileStorage& fs, const std::string& path, const char* name, int rows, int cols) {
  const std::string where = "camera_info '" + path + "': field '" + name + "' ";
  const cv::FileNode n = fs[name];
  if (n.empty() || !n.isMap()) throw InputError(where + "is missing (expected rows, cols and data)");
  const cv::FileNode r = n["rows"], c = n["cols"], d = n["data"];
  if (r.empty() || c.empty() || d.empty() || !d.isSeq()) throw InputError(where + "needs rows, cols and a data list");
  const int nr = static_cast<int>(r), nc = static_cast<int>(c);
  if ((rows > 0 && nr != rows) || (cols > 0 && nc != cols) || nr <= 0 || nc <= 0 ||
      static_cast<std::size_t>(nr) * static_cast<std::size_t>(nc) != d.size()) {
    throw InputError(where + "is " + std::to_string(nr) + "x" + std::to_string(nc) + " with " +
                     std::to_string(d.size()) + " values, expected " + std::to_string(rows) + "x" +
                     (cols > 0 ? std::to_string(cols) : std::string("N")));
  }
  cv::Mat m(nr, nc, CV_64F);
  for (int i = 0; i < nr * nc; ++i) {
    const cv::FileNode v = d[i];
    if (!v.isReal() && !v.isInt()) throw InputError(where + "value " + std::to_string(i) + " is not a number");
    m.at<double>(i) = static_cast<double>(v);
  }
  if (!cv::checkRange(m)) throw InputError(where + "holds a non-finite value");
  return m;
}

CameraInfoFile read_camera_info(const std::string& path) {
  // camera_info files are plain YAML; OpenCV's reader wants its directive first.
  const std::string text = "%YAML:1.0\n---\n" + read_text_file(path);
  cv::FileStorage fs;
  try {
    fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    throw InputError("camera_info '" + path + "' is not YAML OpenCV can parse: " + e.what());
  }
  if (!fs.isOpened()) throw InputError("camera_info '" + path + "' is not YAML OpenCV can parse");
  CameraInfoFile c;
  const cv::FileNode w = fs["image_width"], h = fs["image_height"];
  if (w.empty() || h.empty()) throw InputError("camera_info '" + path + "': image_width / image_height missing");
  c.size = cv::Size(static_cast<int>(w), static_cast<int>(h));
  const std::string model =
      fs["distortion_model"].empty() ? "plumb_bob" : static_cast<std::string>(fs["distortion_model"]);
  if (model != "plumb_bob" && model != "rational_polynomial") {
    throw InputError("camera_info '" + path + "': distortion_model '" + model +
                     "' is not one OpenCV's pinhole model reads (plumb_bob or rational_polynomial)");
  }
  c.K = cv::Matx33d(read_ros_matrix(fs, path, "camera_matrix", 3, 3));
  c.D = read_ros_matrix(fs, path, "distortion_coefficients", 1, 0);
  if (c.D.cols != 4 && c.D.cols != 5 && c.D.cols != 8 && c.D.cols != 12 && c.D.cols != 14) {
    throw InputError("camera_info '" + path + "': distortion has " + std::to_string(c.D.cols) +
                     " coefficients, expected 4, 5, 8, 12 or 14");
  }
  c.R = cv::Matx33d(read_ros_matrix(fs, path, "rectification_matrix", 3, 3));
  c.P = cv::Matx34d(read_ros_matrix(fs, path, "projection_matrix", 3, 4));
  return c;
}

/// A stereo calibration from the left and right camera_info of a rectified pair (what ROS's
/// camera_calibration writes from cv::stereoRectify): R2 x_right = R1 x_left + t with
/// t = (P2[0,3] / P2[0,0], P2[1,3] / P2[1,1], 0), so x_right = R2^T R1 x_left + R2^T t.
StereoCalibration read_camera_info_pair(const std::string& left, const std::string& right) {
  const CameraInfoFile l = read_camera_info(left), r = read_camera_info(right);
  const std::string both = "camera_info '" + left + "' and '" + right + "'";
  if (l.size != r.size) {
    throw InputError(both + " are for different image sizes (" + std::to_string(l.size.width) + "x" +
                     std::to_string(l.size.height) + " and " + std::to_string(r.size.width) + "x" +
                     std::to_string(r.size.height) + ")");
  }
  if (std::abs(l.P(0, 3)) > 1e-9 * std::abs(l.P(0, 0)) || std::abs(r.P(0, 3)) + std::abs(r.P(1, 3)) == 0.0) {
    throw InputError(both +
                     ": the left projection must have no translation and the right one the baseline "
                     "(P[0,3] = -f B): give LEFT,RIGHT in that order, from a stereo calibration");
  }
  StereoCalibration c;
  c.source = left + "," + right;
  c.image_size = l.size;
  c.M1 = l.K;
  c.M2 = r.K;
  c.D1 = l.D;
  c.D2 = r.D;
  const cv::Vec3d t(r.P(0, 3) / r.P(0, 0), r.P(1, 3) / r.P(1, 1), 0.0);
  c.R = r.R.t() * l.R;
  const cv::Vec3d T = r.R.t() * t;
  c.T_m = T;
  if (cv::norm(T) > 0.5) {
    throw InputError(both + ": a baseline of " + std::to_string(cv::norm(T)) +
                     " m; camera_info projections are in metres (the ROS convention): is this file in millimetres?");
  }
  for (const auto* m : {&l.R, &r.R}) {
    if (cv::norm(m->t() * *m - cv::Matx33d::eye()) > 1e-3 || cv::determinant(*m) < 0.99) {
      throw InputError(both + ": a rectification_matrix is not a rotation");
    }
  }
  return c;
}

}  // namespace

StereoCalibration read_stereo_calibration(const std::string& path, LengthUnit t_unit) {
  if (const auto comma = path.find(','); comma != std::string::npos) {
    return read_camera_info_pair(path.substr(0, comma), path.substr(comma + 1));
  }
  check_storage_path(path, false, "calibration");
  if (std::ifstream f(path); f) {
    std::string head(4096, '\0');
    f.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(f.gcount()));
    if (head.find("camera_matrix:") != std::string::npos && head.find("M1") == std::string::npos) {
      throw InputError("calibration '" + path +
                       "' is a ROS camera_info file, which holds one camera: give the pair as LEFT.yaml,RIGHT.yaml");
    }
  }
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
