#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "ts/io/calibration.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/stereo/elas.hpp"

namespace {
const std::string kInvivo = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/";

std::string write_tmp(const std::string& name, const std::string& text) {
  std::ofstream(name) << text;
  return name;
}
}  // namespace

TEST_CASE("The in-vivo calibration reads in metres and rectifies to f = 630 px, B = 4.14 mm", "[io][calibration]") {
  const auto c = ts::io::read_stereo_calibration(kInvivo + "calibration_720x576.yaml");
  CHECK(c.image_size == cv::Size(720, 576));
  CHECK(c.T_m[0] == Approx(-4.1434e-3).epsilon(1e-4));
  const auto m = ts::io::read_stereo_calibration(kInvivo + "calibration_720x576.yaml", ts::io::LengthUnit::m);
  CHECK(m.T_m[0] == Approx(-4.1434).epsilon(1e-4));
  const auto r = ts::io::compute_rectification(c, {720, 576});
  CHECK(r.camera.f_px == Approx(630.0).margin(5.0));
  CHECK(r.camera.baseline_m == Approx(4.1435e-3).epsilon(1e-3));
  CHECK(r.camera.doffs == Approx(0.0f).margin(1e-3));
  CHECK_THROWS_WITH(ts::io::compute_rectification(c, {1280, 1024}),
                    Catch::Contains("made for 720x576 images but the frames are 1280x1024"));
}

TEST_CASE("T stored 1x3 or 3x1 reads the same; bad files name the field", "[io][calibration]") {
  const std::string body =
      "%YAML:1.0\n---\n"
      "M1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 600., 0., 360., 0., 600., 288., 0., 0., 1. ]\n"
      "M2: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 600., 0., 360., 0., 600., 288., 0., 0., 1. ]\n"
      "D1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n"
      "D2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n"
      "R: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]\n";
  const auto a = ts::io::read_stereo_calibration(write_tmp(
      "ts_calib_a.yaml", body + "T: !!opencv-matrix\n   rows: 1\n   cols: 3\n   dt: d\n   data: [ -5., 0., 0. ]\n"));
  const auto b = ts::io::read_stereo_calibration(write_tmp(
      "ts_calib_b.yaml", body + "T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -5., 0., 0. ]\n"));
  CHECK(a.T_m == b.T_m);
  CHECK(a.T_m[0] == Approx(-0.005));
  CHECK(a.image_size == cv::Size(0, 0));
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration(write_tmp("ts_calib_c.yaml", body)),
                    Catch::Contains("field 'T' is missing"));
  CHECK_THROWS_WITH(
      ts::io::read_stereo_calibration(write_tmp(
          "ts_calib_d.yaml", body + "T: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: d\n   data: [ -5., 0. ]\n")),
      Catch::Contains("expected 3"));
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration("/nonexistent/calib.yaml"),
                    Catch::Contains("cannot open calibration '/nonexistent/calib.yaml': No such file or directory"));
  for (const char* f : {"ts_calib_a.yaml", "ts_calib_b.yaml", "ts_calib_c.yaml", "ts_calib_d.yaml"}) {
    std::remove(f);
  }
}

TEST_CASE("Reconstruction of the real in-vivo pair: dense and at a plausible depth", "[io][calibration][stereo]") {
  const auto c = ts::io::read_stereo_calibration(kInvivo + "calibration_720x576.yaml");
  const auto r = ts::io::compute_rectification(c, {720, 576});
  cv::Mat l, rr;
  ts::io::rectify(r, ts::io::load_gray(kInvivo + "left_0000.png"), ts::io::load_gray(kInvivo + "right_0000.png"), l,
                  rr);
  for (const auto preset : {ts::kernels::stereo::ElasPreset::middlebury, ts::kernels::stereo::ElasPreset::robotics}) {
    auto p = ts::kernels::stereo::elas_params(preset);
    p.disp_max = 128;
    ts::kernels::stereo::Elas elas(p, 720, 576);
    ts::Image<float> d(720, 576), xyz(720, 576, 3);
    REQUIRE(elas.compute(ts::io::view_of(l), ts::io::view_of(rr), d).is_ok());
    ts::kernels::reproject(d.cview(), r.camera, xyz);
    std::vector<float> z;
    for (int v = 0; v < 576; ++v) {
      for (int u = 0; u < 720; ++u) {
        if (!std::isnan(xyz.at(u, v, 2))) {
          z.push_back(xyz.at(u, v, 2));
        }
      }
    }
    INFO(ts::kernels::stereo::to_string(preset) << ": " << z.size() << " points");
    CHECK(z.size() >= 720u * 576u / 2);
    std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2), z.end());
    CHECK(z[z.size() / 2] == Approx(0.075).margin(0.01));  // OpenCV SGBM: about 75 mm
  }
}

namespace {

/// A ROS camera_info YAML file (camera_calibration_parsers' layout) for one camera.
std::string camera_info_text(const std::string& name, cv::Size size, const cv::Mat& K, const cv::Mat& D,
                             const cv::Mat& R, const cv::Mat& P) {
  auto block = [](const char* key, const cv::Mat& m) {
    std::string s = std::string(key) + ":\n  rows: " + std::to_string(m.rows) + "\n  cols: " + std::to_string(m.cols) +
                    "\n  data: [";
    for (int i = 0; i < static_cast<int>(m.total()); ++i) {
      char b[40];
      std::snprintf(b, sizeof b, "%s%.17g", i ? ", " : "", m.at<double>(i));
      s += b;
    }
    return s + "]\n";
  };
  return "image_width: " + std::to_string(size.width) + "\nimage_height: " + std::to_string(size.height) +
         "\ncamera_name: " + name + "\n" + block("camera_matrix", K) + "distortion_model: plumb_bob\n" +
         block("distortion_coefficients", D.reshape(1, 1)) + block("rectification_matrix", R) +
         block("projection_matrix", P);
}

}  // namespace

TEST_CASE("ROS camera_info pair: the same camera as its FileStorage file, the same maps", "[io][calibration]") {
  const auto fsc = ts::io::read_stereo_calibration(kInvivo + "calibration_720x576.yaml", ts::io::LengthUnit::mm);
  const cv::Size size(720, 576);
  // The camera_info files ROS's camera_calibration would write for this calibration (metres).
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(cv::Mat(fsc.M1), fsc.D1, cv::Mat(fsc.M2), fsc.D2, size, cv::Mat(fsc.R), cv::Mat(fsc.T_m), R1, R2,
                    P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 0.0, size);
  const std::string left =
      write_tmp("ts_ci_left.yaml", camera_info_text("left", size, cv::Mat(fsc.M1), fsc.D1, R1, P1));
  const std::string right =
      write_tmp("ts_ci_right.yaml", camera_info_text("right", size, cv::Mat(fsc.M2), fsc.D2, R2, P2));
  const auto ci = ts::io::read_stereo_calibration(left + "," + right);
  CHECK(ci.image_size == size);
  CHECK(cv::norm(ci.R - fsc.R) < 1e-6);  // stereoRectify's R1, R2 round through Rodrigues
  CHECK(cv::norm(ci.T_m - fsc.T_m) < 1e-9);
  const auto a = ts::io::compute_rectification(fsc, size);
  const auto b = ts::io::compute_rectification(ci, size);
  for (const auto& [x, y] : {std::pair{&a.map1x, &b.map1x}, std::pair{&a.map1y, &b.map1y},
                             std::pair{&a.map2x, &b.map2x}, std::pair{&a.map2y, &b.map2y}}) {
    CHECK(cv::norm(*x, *y, cv::NORM_INF) < 1e-3);  // pixels
  }
  CHECK(b.camera.f_px == Approx(a.camera.f_px).epsilon(1e-9));
  CHECK(b.camera.baseline_m == Approx(a.camera.baseline_m).epsilon(1e-6));

  // One camera_info file alone; two sizes; millimetres; the pair given right first.
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration(left),
                    Catch::Contains("holds one camera") && Catch::Contains("LEFT.yaml,RIGHT.yaml"));
  const std::string small =
      write_tmp("ts_ci_small.yaml", camera_info_text("right", {640, 480}, cv::Mat(fsc.M2), fsc.D2, R2, P2));
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration(left + "," + small), Catch::Contains("different image sizes"));
  cv::Mat P2mm = P2.clone();
  P2mm.at<double>(0, 3) *= 1000.0;
  const std::string mm = write_tmp("ts_ci_mm.yaml", camera_info_text("right", size, cv::Mat(fsc.M2), fsc.D2, R2, P2mm));
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration(left + "," + mm), Catch::Contains("in millimetres?"));
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration(right + "," + left), Catch::Contains("LEFT,RIGHT in that order"));
  const std::string cut = write_tmp("ts_ci_cut.yaml",
                                    "image_width: 720\nimage_height: 576\ncamera_matrix:\n  rows: 3\n"
                                    "  cols: 3\n  data: [1, 0, 0]\n");
  CHECK_THROWS_WITH(ts::io::read_stereo_calibration(cut + "," + right),
                    Catch::Contains("ts_ci_cut.yaml': field 'camera_matrix' is 3x3 with 3 values"));
  for (const char* f : {"ts_ci_left.yaml", "ts_ci_right.yaml", "ts_ci_small.yaml", "ts_ci_mm.yaml", "ts_ci_cut.yaml"}) {
    std::remove(f);
  }
}

TEST_CASE("The in-vivo calibration rectifies the shared pair: matched features on the same row", "[io][calibration]") {
  const auto c = ts::io::read_stereo_calibration(kInvivo + "calibration_720x576.yaml");
  const auto r = ts::io::compute_rectification(c, {720, 576});
  const cv::Mat raw_l = ts::io::load_gray(kInvivo + "left_0000.png"),
                raw_r = ts::io::load_gray(kInvivo + "right_0000.png");
  cv::Mat l, rr;
  ts::io::rectify(r, raw_l, raw_r, l, rr);
  // Corners of the left image (sub-pixel) matched into the right one by pyramidal Lucas-Kanade,
  // kept when the backward match returns within 0.5 px; the fraction whose rows differ by less than
  // 1 px, rectified and raw.
  auto same_row_fraction = [](const cv::Mat& a, const cv::Mat& b, std::size_t& matches) {
    std::vector<cv::Point2f> pa, pb, back;
    cv::goodFeaturesToTrack(a, pa, 2000, 0.01, 7);
    cv::cornerSubPix(a, pa, {5, 5}, {-1, -1}, {cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 30, 0.01});
    std::vector<unsigned char> ok, ok_back;
    std::vector<float> err;
    cv::calcOpticalFlowPyrLK(a, b, pa, pb, ok, err, {21, 21}, 4);
    cv::calcOpticalFlowPyrLK(b, a, pb, back, ok_back, err, {21, 21}, 4);
    std::size_t good = 0;
    matches = 0;
    for (std::size_t i = 0; i < pa.size(); ++i) {
      if (!ok[i] || !ok_back[i] || cv::norm(back[i] - pa[i]) > 0.5) continue;
      ++matches;
      good += std::abs(pa[i].y - pb[i].y) < 1.0f ? 1 : 0;
    }
    return matches > 0 ? static_cast<double>(good) / static_cast<double>(matches) : 0.0;
  };
  std::size_t n_rect = 0, n_raw = 0, n_wrong = 0;
  const double rect = same_row_fraction(l, rr, n_rect);
  const double raw = same_row_fraction(raw_l, raw_r, n_raw);
  // The check can fail: a calibration whose right camera is tilted by 0.5 degree more about the
  // baseline's perpendicular (x) puts the rows apart.
  auto tilted = c;
  cv::Matx33d Rx;
  cv::Rodrigues(cv::Vec3d(0.5 * CV_PI / 180.0, 0.0, 0.0), Rx);
  tilted.R = Rx * c.R;
  cv::Mat tl, tr;
  ts::io::rectify(ts::io::compute_rectification(tilted, {720, 576}), raw_l, raw_r, tl, tr);
  const double wrong = same_row_fraction(tl, tr, n_wrong);
  INFO("rectified: " << rect << " of " << n_rect << " matches; raw: " << raw << " of " << n_raw
                     << "; tilted calibration: " << wrong << " of " << n_wrong);
  CHECK(n_rect >= 500);
  CHECK(rect >= 0.90);
  CHECK(wrong < 0.5);
}
