#include "ts/hal/mock/scene.hpp"

#include <cmath>
#include <stdexcept>

#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"

#ifndef TS_DATA_DIR
#define TS_DATA_DIR "tests/data"
#endif

namespace ts::hal::mock {

Phantom::Phantom(const PhantomShape& shape, cv::Mat texture) : shape_(shape), texture_(std::move(texture)) {
  if (texture_.empty() || texture_.type() != CV_8UC3) {
    throw std::invalid_argument("phantom: the texture must be a non-empty 8-bit BGR image");
  }
  if (!(shape_.width_m > 0.0 && shape_.depth_m > 0.0 && shape_.dome_m >= 0.0 && shape_.ripple_period_m > 0.0)) {
    throw std::invalid_argument("phantom: width, depth and ripple period must be positive, the dome non-negative");
  }
}

double Phantom::height(double x, double y) const noexcept {
  const double a = 2.0 * x / shape_.width_m, b = 2.0 * y / shape_.depth_m;
  const double r = std::sqrt(a * a + b * b);
  if (r >= 1.0) {
    return 0.0;
  }
  const double c = std::cos(0.5 * kPi * r);
  const double lobes =
      std::sin(2.0 * kPi * x / shape_.ripple_period_m) * std::sin(2.0 * kPi * y / (0.8 * shape_.ripple_period_m) + 0.7);
  return (shape_.dome_m + shape_.ripple_m * lobes) * c * c;
}

Vec3 Phantom::normal(double x, double y) const noexcept {
  constexpr double h = 1e-5;
  const double dx = (height(x + h, y) - height(x - h, y)) / (2 * h);
  const double dy = (height(x, y + h) - height(x, y - h)) / (2 * h);
  return Vec3(-dx, -dy, 1.0).normalized();
}

Pose default_camera_T_stage() {
  // Tissue z towards the camera, tilted 25 degrees about the camera's x axis; rim centre 72 mm away.
  const Mat3 R =
      (Eigen::AngleAxisd(deg_to_rad(25.0), Vec3::UnitX()) * Eigen::AngleAxisd(kPi, Vec3::UnitX())).toRotationMatrix();
  return make_pose(R, Vec3(0.0, 0.0, 0.072));
}

Pose default_camera_T_marker() {
  // Plate facing the camera (20 degrees off), rotated 20 degrees in its plane, in the lower half
  // of the view just above the tissue; the shaft leaves towards the upper right.
  const Mat3 R = (Eigen::AngleAxisd(deg_to_rad(20.0), Vec3::UnitX()) * Eigen::AngleAxisd(kPi, Vec3::UnitX()) *
                  Eigen::AngleAxisd(deg_to_rad(20.0), Vec3::UnitZ()))
                     .toRotationMatrix();
  return make_pose(R, Vec3(-0.014, 0.012, 0.060));
}

std::string default_texture_path() {
  return std::string(TS_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
}

cv::Mat load_texture(const std::string& path) {
  const std::string p = path.empty() ? default_texture_path() : path;
  return io::load_bgr(p);
}

}  // namespace ts::hal::mock
