// The scan plan file written by `tissue-scan plan` and read by the scan: the polyline the operator
// drew on the reference left image, in its pixels (the scan lifts it to the reference surface
// with the reference point cloud when it starts). OpenCV FileStorage YAML:
//   image          the reference image's path, as given
//   image_width, image_height
//   points         N x 2 matrix of (u, v) pixels, N >= 1
//   task           "hold" or "sweep";  spacing_mm, speed_mm_s
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace ts::io {

struct PlanFile {
  std::string image;
  int image_width = 0, image_height = 0;
  std::vector<Eigen::Vector2d> points;
  std::string task = "sweep";
  double spacing_mm = 1.0;
  double speed_mm_s = 2.0;
};

/// Throws InputError naming the file when it cannot be written or the plan is empty.
void write_plan_file(const std::string& path, const PlanFile& plan);
/// Throws InputError naming the file and the field on any problem (no points, a point outside the
/// image, an unknown task, a non-positive spacing or speed).
[[nodiscard]] PlanFile read_plan_file(const std::string& path);

/// "u1,v1;u2,v2;..." (pixels; spaces separate points too). Throws InputError naming `option` and
/// the bad item.
[[nodiscard]] std::vector<Eigen::Vector2d> parse_points(const std::string& text, const std::string& option);

}  // namespace ts::io
