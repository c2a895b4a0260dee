// The bench world's scene and stereo renderer: ground truth consistent with the camera geometry,
// poses that put tissue points where they are drawn, determinism, the marker, a real stereo pair
// (StereoSGBM agrees with the ground truth), and the simulated endoscope's rate and latency.
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "ts/hal/clock.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/io/calibration.hpp"
#include "ts/kernels/dispatch.hpp"

using namespace ts;
using hal::mock::Label;

namespace {

const std::string kData = TS_TEST_DATA_DIR;

hal::mock::BenchConfig config(hal::MotionKind kind = hal::MotionKind::profile1, hal::Axis axis = hal::Axis::y,
                              std::uint64_t seed = 1) {
  hal::mock::BenchConfig c;
  c.motion = {kind, axis, seed};
  c.seed = seed;
  c.texture = kData + "/tracking/surgt_labelling_invivo/left_0000.png";
  return c;
}

/// The rectified camera in double precision.
struct Cam {
  double f_px, cx, cy, baseline_m;
};
Cam cam_of(const hal::mock::BenchWorld& w) {
  const auto& c = w.config().rig.camera;
  return {static_cast<double>(c.f_px), static_cast<double>(c.cx), static_cast<double>(c.cy),
          static_cast<double>(c.baseline_m)};
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST_CASE("The endoscope rig is the shared calibration's rectified pair", "[hal][mock][bench]") {
  const auto calib = io::read_stereo_calibration(kData + "/tracking/surgt_labelling_invivo/calibration_720x576.yaml");
  const auto rect = io::compute_rectification(calib, {720, 576});
  const hal::mock::EndoscopeRig rig;
  CHECK(rig.camera.f_px == Approx(rect.camera.f_px).margin(1e-3));
  CHECK(rig.camera.cx == Approx(rect.camera.cx).margin(1e-3));
  CHECK(rig.camera.cy == Approx(rect.camera.cy).margin(1e-3));
  CHECK(rig.camera.baseline_m == Approx(rect.camera.baseline_m).margin(1e-8));
  CHECK(rig.width_px == 720);
  CHECK(rig.height_px == 576);
}

TEST_CASE("Rendered depth lies on the phantom and disparity is f B / z", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config());
  hal::mock::RenderedPair pair;
  const double t = 0.8;
  world.render(t, 20, pair);
  const Cam cam = cam_of(world);
  const Pose T_T_C = world.tissue_pose(t).inverse();
  int tissue = 0, checked = 0;
  double worst = 0.0;
  for (int y = 0; y < pair.left.rows; y += 5) {
    for (int x = 0; x < pair.left.cols; x += 5) {
      if (pair.labels_left.at<std::uint8_t>(y, x) != static_cast<std::uint8_t>(Label::tissue)) {
        continue;
      }
      ++tissue;
      const double z = static_cast<double>(pair.depth_left_m.at<float>(y, x));
      REQUIRE(std::isfinite(z));
      REQUIRE(static_cast<double>(pair.disparity_left_px.at<float>(y, x)) * z ==
              Approx(cam.f_px * cam.baseline_m).epsilon(1e-5));
      const Vec3 P((x - cam.cx) / cam.f_px * z, (y - cam.cy) / cam.f_px * z, z);
      const Vec3 q = T_T_C * P;
      if (!world.phantom().contains(q.x(), q.y())) {
        continue;
      }
      worst = std::max(worst, std::abs(q.z() - world.phantom().height(q.x(), q.y())));
      ++checked;
      // The normal is the surface's, seen from the camera.
      const cv::Vec3f n = pair.normals_left.at<cv::Vec3f>(y, x);
      const Vec3 n_true = world.tissue_pose(t).linear() * world.phantom().normal(q.x(), q.y());
      CHECK(n_true.dot(Eigen::Vector3f(n[0], n[1], n[2]).cast<double>()) > 0.995);
    }
  }
  CHECK(tissue > 8000);  // most of the view is tissue
  CHECK(checked > 8000);
  CHECK(worst < 5e-5);  // the 1 mm mesh follows the height field within 0.05 mm (chord error)
  // The depth range is the bench's: 60-80 mm.
  double lo = 1.0, hi = 0.0;
  for (int y = 0; y < pair.left.rows; ++y) {
    for (int x = 0; x < pair.left.cols; ++x) {
      if (pair.labels_left.at<std::uint8_t>(y, x) == static_cast<std::uint8_t>(Label::tissue)) {
        lo = std::min(lo, static_cast<double>(pair.depth_left_m.at<float>(y, x)));
        hi = std::max(hi, static_cast<double>(pair.depth_left_m.at<float>(y, x)));
      }
    }
  }
  CHECK(lo > 0.055);
  CHECK(hi < 0.085);
}

TEST_CASE("Left and right views agree through the ground-truth disparity", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config());
  hal::mock::RenderedPair pair;
  world.render(0.0, 0, pair);
  int n = 0, agree = 0;
  for (int y = 10; y < pair.left.rows - 10; y += 4) {
    for (int x = 60; x < pair.left.cols - 10; x += 4) {
      if (pair.labels_left.at<std::uint8_t>(y, x) != static_cast<std::uint8_t>(Label::tissue)) {
        continue;
      }
      const float d = pair.disparity_left_px.at<float>(y, x);
      const int xr = static_cast<int>(std::lround(x - d));
      if (xr < 0 || pair.labels_right.at<std::uint8_t>(y, xr) != static_cast<std::uint8_t>(Label::tissue)) {
        continue;
      }
      ++n;
      agree += std::abs(pair.depth_right_m.at<float>(y, xr) - pair.depth_left_m.at<float>(y, x)) < 2e-4f;
    }
  }
  REQUIRE(n > 5000);
  CHECK(static_cast<double>(agree) / n > 0.98);
}

TEST_CASE("A point fixed on the tissue is drawn where the ground-truth pose projects it", "[hal][mock][bench]") {
  // A white texture with one black dot at texture coordinates (0.3, 0.6).
  cv::Mat tex(600, 800, CV_8UC3, cv::Scalar(230, 230, 230));
  cv::circle(tex, cv::Point(240, 360), 6, cv::Scalar(0, 0, 0), cv::FILLED, cv::LINE_AA);
  const std::string path = "ts_test_dot_texture.png";
  REQUIRE(cv::imwrite(path, tex));
  auto cfg = config(hal::MotionKind::profile1, hal::Axis::y);
  cfg.texture = path;
  cfg.render.noise_sigma = 0.0;
  cfg.render.blur_sigma_px = 0.0;
  cfg.render.specular = 0.0;
  hal::mock::BenchWorld world(cfg);
  std::remove(path.c_str());
  const auto& sh = world.phantom().shape();
  const Vec3 p_T = world.phantom().point((240.0 / 799.0 - 0.5) * sh.width_m, (360.0 / 599.0 - 0.5) * sh.depth_m);
  const Cam cam = cam_of(world);
  hal::mock::RenderedPair pair;
  for (const double t : {0.0, 0.75, 2.1}) {
    world.render(t, 1, pair);
    const Vec3 P = world.tissue_pose(t) * p_T;
    const double u = cam.f_px * P.x() / P.z() + cam.cx, v = cam.f_px * P.y() / P.z() + cam.cy;
    const double d = cam.f_px * cam.baseline_m / P.z();
    for (int view = 0; view < 2; ++view) {
      const cv::Mat& img = view == 0 ? pair.left : pair.right;
      const double ue = view == 0 ? u : u - d;
      cv::Mat grey;
      cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
      // Darkness-weighted centroid in a window around the prediction.
      double sw = 0.0, sx = 0.0, sy = 0.0;
      const int cx = static_cast<int>(std::lround(ue)), cy = static_cast<int>(std::lround(v));
      const cv::Rect win = cv::Rect(cx - 15, cy - 15, 31, 31) & cv::Rect(0, 0, grey.cols, grey.rows);
      REQUIRE(win.area() == 31 * 31);
      const double background = cv::mean(grey(win)).val[0];
      for (int y = win.y; y < win.y + win.height; ++y) {
        for (int x = win.x; x < win.x + win.width; ++x) {
          const double w = std::max(0.0, 0.8 * background - grey.at<std::uint8_t>(y, x));
          sw += w;
          sx += w * x;
          sy += w * y;
        }
      }
      INFO("t " << t << " view " << view << " predicted (" << ue << ", " << v << ")");
      REQUIRE(sw > 0.0);
      CHECK(sx / sw == Approx(ue).margin(0.35));
      CHECK(sy / sw == Approx(v).margin(0.35));
    }
  }
  // The profile moved the dot by 1.5 sin(2 pi t / 3) mm along the stage's y between t = 0 and
  // t = 0.75 s: its 3D position says so exactly.
  const Vec3 moved = world.tissue_pose(0.75) * p_T - world.tissue_pose(0.0) * p_T;
  CHECK(moved.norm() == Approx(1.5e-3).epsilon(1e-9));
}

TEST_CASE("The same seed renders bit-identical frames; another seed other noise", "[hal][mock][bench]") {
  hal::mock::BenchWorld a(config(hal::MotionKind::free_form, hal::Axis::x, 5));
  hal::mock::BenchWorld b(config(hal::MotionKind::free_form, hal::Axis::x, 5));
  hal::mock::BenchWorld c(config(hal::MotionKind::free_form, hal::Axis::x, 6));
  hal::mock::RenderedPair pa, pb, pc;
  a.render(1.2, 30, pa);
  b.render(1.2, 30, pb);
  c.render(1.2, 30, pc);
  auto same = [](const cv::Mat& x, const cv::Mat& y) {
    return x.size() == y.size() && x.type() == y.type() && cv::norm(x, y, cv::NORM_INF) == 0.0;
  };
  CHECK(same(pa.left, pb.left));
  CHECK(same(pa.right, pb.right));
  cv::Mat da = pa.disparity_left_px.clone(), db = pb.disparity_left_px.clone();
  cv::patchNaNs(da, -1.0);
  cv::patchNaNs(db, -1.0);
  CHECK(same(da, db));
  CHECK_FALSE(same(pa.left, pc.left));
  // Noise of about 2 grey levels: the difference of two frames of one static scene has sigma 2 sqrt 2.
  auto s = config(hal::MotionKind::still);
  hal::mock::BenchWorld w(s);
  hal::mock::RenderedPair f1, f2;
  w.render(0.0, 1, f1);
  w.render(0.0, 2, f2);
  cv::Mat diff;
  cv::subtract(f1.left, f2.left, diff, cv::noArray(), CV_32F);
  cv::Scalar mean, sd;
  cv::meanStdDev(diff.reshape(1), mean, sd);
  CHECK(sd[0] == Approx(2.0 * std::sqrt(2.0)).epsilon(0.15));
}

TEST_CASE("The probe carries the KeyDot plate's 21 circles in view", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config());
  hal::mock::RenderedPair pair;
  world.render(0.0, 0, pair);
  for (const cv::Mat* img : {&pair.left, &pair.right}) {
    const cv::Mat& labels = img == &pair.left ? pair.labels_left : pair.labels_right;
    cv::Mat grey, dark;
    cv::cvtColor(*img, grey, cv::COLOR_BGR2GRAY);
    dark = (grey < 110) & (labels == static_cast<int>(Label::marker));
    cv::Mat cc, stats, centroids;
    const int n = cv::connectedComponentsWithStats(dark, cc, stats, centroids);
    int circles = 0;
    for (int i = 1; i < n; ++i) {
      circles += stats.at<int>(i, cv::CC_STAT_AREA) > 20;
    }
    CHECK(circles == 21);
  }
  // The shaft and the probe body are in view too.
  CHECK(cv::countNonZero(pair.labels_left == static_cast<int>(Label::shaft)) > 2000);
  CHECK(cv::countNonZero(pair.labels_left == static_cast<int>(Label::probe)) > 2000);
}

TEST_CASE("StereoSGBM on a rendered pair finds the ground-truth disparity", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config(hal::MotionKind::free_form, hal::Axis::x, 2));
  hal::mock::RenderedPair pair;
  world.render(2.0, 50, pair);
  cv::Mat gl, gr;
  cv::cvtColor(pair.left, gl, cv::COLOR_BGR2GRAY);
  cv::cvtColor(pair.right, gr, cv::COLOR_BGR2GRAY);
  auto sgbm = cv::StereoSGBM::create(0, 64, 5, 8 * 25, 32 * 25, 1, 0, 10, 100, 2, cv::StereoSGBM::MODE_SGBM);
  cv::Mat d16;
  sgbm->compute(gl, gr, d16);
  std::vector<double> err;
  int within1 = 0;
  for (int y = 0; y < d16.rows; y += 2) {
    for (int x = 80; x < d16.cols; x += 2) {
      const short d = d16.at<short>(y, x);
      if (d <= 0 || pair.labels_left.at<std::uint8_t>(y, x) != static_cast<std::uint8_t>(Label::tissue)) {
        continue;
      }
      const double e = std::abs(d / 16.0 - static_cast<double>(pair.disparity_left_px.at<float>(y, x)));
      err.push_back(e);
      within1 += e < 1.0;
    }
  }
  REQUIRE(err.size() > 20000);
  CHECK(median(err) < 0.4);
  CHECK(static_cast<double>(within1) / static_cast<double>(err.size()) > 0.9);
}

TEST_CASE("The simulated endoscope delivers 25 Hz pairs 40 ms late, stamped at exposure", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config());
  hal::VirtualClock clock(1'000'000'000);
  hal::mock::SimStereoCamera cam(world, clock);
  REQUIRE(cam.configure().is_ok());
  CHECK(cam.info().width_px == 720);
  CHECK(cam.info().rectified);
  REQUIRE(cam.activate().is_ok());
  hal::StereoFrame f;
  f.left.reset(720, 576, 3);
  f.right.reset(720, 576, 3);
  clock.advance_ns(39'000'000);
  CHECK(cam.grab(f, 0).code() == StatusCode::error);  // exposed at 0, delivered at 40 ms
  clock.advance_ns(1'000'000);
  REQUIRE(cam.grab(f, 0).is_ok());
  CHECK(f.sequence == 0);
  CHECK(f.capture_ns == 1'000'000'000);
  CHECK(f.rectified);
  CHECK(cam.grab(f, 0).code() == StatusCode::error);  // nothing new yet
  clock.advance_ns(160'000'000);                      // now 200 ms: pairs 1..4 delivered
  REQUIRE(cam.grab(f, 0).is_ok());
  CHECK(f.sequence == 4);
  CHECK(f.capture_ns == 1'160'000'000);
  CHECK(cam.dropped() == 3);
  // The pixels are the world's render of that exposure time.
  hal::mock::RenderedPair ref;
  world.render(0.16, 4, ref);
  CHECK(std::memcmp(f.left.view().row(300), ref.left.ptr(300), 720 * 3) == 0);
  hal::StereoFrame wrong;
  wrong.left.reset(640, 480, 3);
  wrong.right.reset(640, 480, 3);
  clock.advance_ns(40'000'000);
  CHECK(cam.grab(wrong, 0).code() == StatusCode::error);
}

TEST_CASE("The SIMD rasteriser and lighting match their scalar references", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config(hal::MotionKind::free_form, hal::Axis::x, 3));
  hal::mock::RenderedPair simd, ref;
  kernels::force_reference(true);
  world.render(1.0, 7, ref);
  kernels::force_reference(false);
  const int total = ref.left.rows * ref.left.cols;
  for (const auto& target : kernels::simd_targets()) {
    const kernels::ScopedTarget only(target.id);
    INFO("target " << target.name);
    world.render(1.0, 7, simd);
    CHECK(cv::countNonZero(simd.labels_left != ref.labels_left) < total / 1000);
    cv::Mat both = (simd.labels_left == ref.labels_left) & (simd.labels_left != 0);
    cv::Mat dz;
    cv::absdiff(simd.depth_left_m, ref.depth_left_m, dz);
    double worst = 0.0;
    cv::minMaxLoc(dz, nullptr, &worst, nullptr, nullptr, both);
    CHECK(worst < 1e-6);  // metres
    for (const auto& [a, b] : {std::pair{&simd.left, &ref.left}, std::pair{&simd.right, &ref.right}}) {
      cv::Mat diff;
      cv::absdiff(*a, *b, diff);
      CHECK(cv::countNonZero(diff.reshape(1) > 2) < total * 3 / 100);
    }
  }
}

TEST_CASE("Scheduled camera faults: lost pairs leave a sequence gap, delayed pairs arrive late", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config());
  hal::VirtualClock clock(0);
  hal::mock::SimStereoCamera cam(world, clock);
  // Pairs exposed in [200, 280) ms are lost (k = 5, 6); pairs exposed in [400, 440) ms (k = 10)
  // arrive 30 ms late.
  cam.schedule({hal::mock::CameraFaultKind::frame_drop, 200'000'000, 80'000'000});
  cam.schedule({hal::mock::CameraFaultKind::frame_delay, 400'000'000, 40'000'000, 30'000'000});
  REQUIRE(cam.configure().is_ok());
  REQUIRE(cam.activate().is_ok());
  hal::StereoFrame f;
  f.left.reset(720, 576, 3);
  f.right.reset(720, 576, 3);
  std::vector<std::uint64_t> seen;
  std::vector<std::int64_t> arrival;
  for (std::int64_t t = 0; t <= 600'000'000; t += 1'000'000) {  // a consumer polling every 1 ms
    clock.sleep_until_ns(t);
    if (cam.grab(f, 0).is_ok()) {
      seen.push_back(f.sequence);
      arrival.push_back(t - f.capture_ns);
    }
  }
  const std::vector<std::uint64_t> expected{0, 1, 2, 3, 4, 7, 8, 9, 10, 11, 12, 13, 14};
  CHECK(seen == expected);
  CHECK(cam.lost() == 2);
  CHECK(cam.dropped() == 0);
  for (std::size_t i = 0; i < seen.size(); ++i) {
    CHECK(arrival[i] == (seen[i] == 10 ? 70'000'000 : 40'000'000));
  }
}

TEST_CASE("Scheduled scene faults: an instrument crosses the tissue, another hides the marker", "[hal][mock][bench]") {
  hal::mock::BenchWorld world(config(hal::MotionKind::still));
  world.schedule({hal::mock::SceneFaultKind::instrument, 1.0, 2.0});
  world.schedule({hal::mock::SceneFaultKind::marker_hidden, 4.0, 1.0});
  CHECK_THROWS_AS(world.schedule({hal::mock::SceneFaultKind::instrument, 0.0, 0.0}), std::invalid_argument);
  const auto count = [](const cv::Mat& labels, Label l) { return cv::countNonZero(labels == static_cast<int>(l)); };
  hal::mock::RenderedPair p;
  world.render(0.5, 0, p);
  CHECK(count(p.labels_left, Label::instrument) == 0);
  const int marker_before = count(p.labels_left, Label::marker);
  CHECK(marker_before > 500);
  world.render(2.0, 1, p);  // halfway: the disc centred at x = 360, y = 288, 40 mm away
  const Cam c = cam_of(world);
  const double disparity = c.f_px * c.baseline_m / 0.040;
  CHECK(p.labels_left.at<std::uint8_t>(288, 360) == static_cast<int>(Label::instrument));
  CHECK(p.labels_right.at<std::uint8_t>(288, static_cast<int>(std::lround(360 - disparity))) ==
        static_cast<int>(Label::instrument));
  CHECK(p.depth_left_m.at<float>(288, 360) == Approx(0.040));
  CHECK(p.disparity_left_px.at<float>(288, 360) == Approx(disparity));
  CHECK(count(p.labels_left, Label::instrument) == Approx(3.14159 * 55 * 55).epsilon(0.05));
  world.render(4.5, 2, p);
  CHECK(count(p.labels_left, Label::marker) == 0);  // the plate is covered
  CHECK(count(p.labels_left, Label::instrument) > 0);
  world.render(5.5, 3, p);
  CHECK(count(p.labels_left, Label::marker) == marker_before);
}
