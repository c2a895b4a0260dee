#include "ts/io/plan_file.hpp"

#include <cmath>
#include <cstdlib>
#include <opencv2/core.hpp>
#include <sstream>

#include "file_storage.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {

namespace {

void check_plan(const PlanFile& p, const std::string& where) {
  if (p.points.empty()) throw InputError(where + ": the plan has no points");
  if (p.task != "hold" && p.task != "sweep") throw InputError(where + ": task '" + p.task + "' is not hold or sweep");
  if (!(p.spacing_mm > 0.0) || !(p.speed_mm_s > 0.0))
    throw InputError(where + ": spacing_mm and speed_mm_s must be > 0");
  for (std::size_t i = 0; i < p.points.size(); ++i) {
    const auto& q = p.points[i];
    if (!q.allFinite() || q.x() < 0 || q.y() < 0 || (p.image_width > 0 && q.x() > p.image_width - 1) ||
        (p.image_height > 0 && q.y() > p.image_height - 1)) {
      throw InputError(where + ": point " + std::to_string(i + 1) + " (" + std::to_string(q.x()) + ", " +
                       std::to_string(q.y()) + ") is outside the " + std::to_string(p.image_width) + "x" +
                       std::to_string(p.image_height) + " image");
    }
  }
}

}  // namespace

std::vector<Eigen::Vector2d> parse_points(const std::string& text, const std::string& option) {
  std::vector<Eigen::Vector2d> out;
  std::string normalised = text;  // ';' separates points; spaces do too
  for (char& ch : normalised) {
    if (ch == ' ' || ch == '\t') ch = ';';
  }
  std::stringstream ss(normalised);
  std::string item;
  while (std::getline(ss, item, ';')) {
    if (item.empty()) continue;
    const auto comma = item.find(',');
    char* end1 = nullptr;
    char* end2 = nullptr;
    const std::string a = comma == std::string::npos ? item : item.substr(0, comma);
    const std::string b = comma == std::string::npos ? "" : item.substr(comma + 1);
    const double u = std::strtod(a.c_str(), &end1), v = std::strtod(b.c_str(), &end2);
    if (comma == std::string::npos || a.empty() || b.empty() || *end1 != '\0' || *end2 != '\0' || !std::isfinite(u) ||
        !std::isfinite(v)) {
      throw InputError(option + ": '" + item + "' is not a point 'u,v' (pixels; points separated by ';')");
    }
    out.emplace_back(u, v);
  }
  if (out.empty()) throw InputError(option + ": no points (expected 'u1,v1;u2,v2;...')");
  return out;
}

void write_plan_file(const std::string& path, const PlanFile& p) {
  check_plan(p, "plan '" + path + "'");
  cv::FileStorage fs = open_storage(path, true, "plan");
  cv::Mat pts(static_cast<int>(p.points.size()), 2, CV_64F);
  for (std::size_t i = 0; i < p.points.size(); ++i) {
    pts.at<double>(static_cast<int>(i), 0) = p.points[i].x();
    pts.at<double>(static_cast<int>(i), 1) = p.points[i].y();
  }
  fs << "image" << p.image << "image_width" << p.image_width << "image_height" << p.image_height << "points" << pts
     << "task" << p.task << "spacing_mm" << p.spacing_mm << "speed_mm_s" << p.speed_mm_s;
  fs.release();
}

PlanFile read_plan_file(const std::string& path) {
  cv::FileStorage fs = open_storage(path, false, "plan");
  PlanFile p;
  fs["image"] >> p.image;
  fs["image_width"] >> p.image_width;
  fs["image_height"] >> p.image_height;
  const cv::Mat pts = read_storage_matrix(fs, "plan", path, "points", 0, 2, "an N x 2 matrix of (u, v) pixels");
  for (int i = 0; i < pts.rows; ++i) p.points.emplace_back(pts.at<double>(i, 0), pts.at<double>(i, 1));
  if (!fs["task"].empty()) fs["task"] >> p.task;
  if (!fs["spacing_mm"].empty()) fs["spacing_mm"] >> p.spacing_mm;
  if (!fs["speed_mm_s"].empty()) fs["speed_mm_s"] >> p.speed_mm_s;
  check_plan(p, "plan '" + path + "'");
  return p;
}

}  // namespace ts::io
