// TissueTracker on the bench world: the textured phantom under free-form motion, rendered by the
// stereo endoscope with exact depth, so the tissue's true motion M = C_T_T(t) C_T_T(0)^-1 is known.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <string>

#include "ts/control/tissue_tracker.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/kernels/geometry/cloud.hpp"

using namespace ts;
using namespace ts::control;

namespace {

constexpr double kFrame_s = 0.04;  // 25 Hz camera

// The bench world's left view with its exact point cloud (from the rendered disparity).
struct Bench {
  hal::mock::BenchWorld world;
  hal::mock::RenderedPair pair;
  Image<float> cloud;

  explicit Bench(hal::MotionKind motion, double noise = 0.0, std::uint64_t seed = 3)
      : world([&] {
          hal::mock::BenchConfig c;
          c.motion = {motion, hal::Axis::x, seed};
          c.seed = seed;
          c.texture = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
          c.render.noise_sigma = noise;
          return c;
        }()),
        cloud(720, 576, 3) {}

  void frame(int k) {
    world.render(kFrame_s * k, static_cast<std::uint64_t>(k), pair);
    const cv::Mat& d = pair.disparity_left_px;
    kernels::reproject(ImageView<const float>(d.ptr<float>(), d.cols, d.rows, static_cast<std::ptrdiff_t>(d.step)),
                       camera(), cloud.view());
  }
  [[nodiscard]] kernels::RectifiedCamera camera() const { return world.config().rig.camera; }
  [[nodiscard]] Pose truth(int k) const { return world.tissue_pose(kFrame_s * k) * world.tissue_pose(0.0).inverse(); }
  [[nodiscard]] ImageView<const std::uint8_t> bgr() const {
    return {pair.left.data, pair.left.cols, pair.left.rows, static_cast<std::ptrdiff_t>(pair.left.step), 3};
  }
};

// A grey disc (an instrument seen end-on) over the image and the cloud, `radius` px at (cx, cy).
void occlude(Bench& b, int cx, int cy, int radius) {
  cv::circle(b.pair.left, {cx, cy}, radius, cv::Scalar(120, 125, 128), cv::FILLED);
  for (int y = std::max(cy - radius, 0); y < std::min(cy + radius, 576); ++y) {
    for (int x = std::max(cx - radius, 0); x < std::min(cx + radius, 720); ++x) {
      if ((x - cx) * (x - cx) + (y - cy) * (y - cy) > radius * radius) continue;
      b.cloud.at(x, y, 2) = 0.04f;  // 40 mm from the camera, in front of the tissue
    }
  }
}

}  // namespace

TEST_CASE("TissueTracker: noise-free free-form motion is tracked within 0.1 mm / 0.1 deg", "[control][tracking]") {
  Bench b(hal::MotionKind::free_form);
  b.frame(0);
  TissueTracker tracker(b.camera());
  const auto init = tracker.init(b.bgr(), b.cloud.cview());
  INFO(init.reason);
  REQUIRE(init.state == TrackState::tracking);
  REQUIRE(init.active == 30);
  double worst_t = 0, worst_r = 0, moved = 0;
  for (int k = 1; k <= 50; ++k) {
    b.frame(k);
    const auto e = tracker.update(b.bgr(), b.cloud.cview());
    INFO("frame " << k << ": " << to_string(e.state) << " " << e.reason);
    REQUIRE(e.T_now_init);
    CHECK(e.state == TrackState::tracking);
    const auto err = pose_error(b.truth(k), *e.T_now_init);
    if (std::getenv("TS_TRACE"))
      std::fprintf(stderr, "k %d err %.4f mm %.4f deg inl %d rms %.4f mm act %d\n", k, m_to_mm(err.translation_m),
                   rad_to_deg(err.rotation_rad), e.inliers, m_to_mm(e.rms_m), e.active);
    worst_t = std::max(worst_t, err.translation_m);
    worst_r = std::max(worst_r, err.rotation_rad);
    moved = std::max(moved, b.truth(k).translation().norm());
  }
  INFO("worst " << m_to_mm(worst_t) << " mm, " << rad_to_deg(worst_r) << " deg; the tissue moved up to "
                << m_to_mm(moved) << " mm");
  CHECK(moved > 1e-3);  // the test means something
  CHECK(worst_t < 1e-4);
  CHECK(worst_r < deg_to_rad(0.1));
}

TEST_CASE("TissueTracker: with sensor noise the error grows gracefully", "[control][tracking]") {
  Bench b(hal::MotionKind::profile1, 2.0);
  b.frame(0);
  TissueTracker tracker(b.camera());
  REQUIRE(tracker.init(b.bgr(), b.cloud.cview()).state == TrackState::tracking);
  double worst_t = 0;
  for (int k = 1; k <= 40; ++k) {
    b.frame(k);
    const auto e = tracker.update(b.bgr(), b.cloud.cview());
    REQUIRE(e.T_now_init);
    worst_t = std::max(worst_t, pose_error(b.truth(k), *e.T_now_init).translation_m);
  }
  INFO("worst translation error " << m_to_mm(worst_t) << " mm");
  CHECK(worst_t < 0.5e-3);
}

TEST_CASE("TissueTracker: a blob stops the ROIs it covers and they are re-initialised when it leaves",
          "[control][tracking]") {
  Bench b(hal::MotionKind::profile1);
  b.frame(0);
  TissueTracker tracker(b.camera());
  REQUIRE(tracker.init(b.bgr(), b.cloud.cview()).state == TrackState::tracking);
  // The blob covers the ROIs around the median ROI position.
  std::vector<float> xs, ys;
  for (const auto& r : tracker.rois()) {
    xs.push_back(r.box.x + 10);
    ys.push_back(r.box.y + 12.5f);
  }
  std::nth_element(xs.begin(), xs.begin() + 15, xs.end());
  std::nth_element(ys.begin(), ys.begin() + 15, ys.end());
  const int cx = static_cast<int>(xs[15]), cy = static_cast<int>(ys[15]), radius = 70;
  int covered_seen = 0, reinit_seen = 0, max_stopped = 0;
  for (int k = 1; k <= 40; ++k) {
    b.frame(k);
    const bool blob = k >= 10 && k < 20;
    if (blob) occlude(b, cx, cy, radius);
    const auto e = tracker.update(b.bgr(), b.cloud.cview());
    INFO("frame " << k << ": " << to_string(e.state) << " " << e.reason);
    REQUIRE(e.T_now_init);  // the uncovered ROIs keep the pose
    CHECK(pose_error(b.truth(k), *e.T_now_init).translation_m < 0.2e-3);
    max_stopped = std::max(max_stopped, e.stopped);
    for (const auto& r : tracker.rois()) {
      const float dx = r.box.x + 10 - static_cast<float>(cx), dy = r.box.y + 12.5f - static_cast<float>(cy);
      const bool under = dx * dx + dy * dy < static_cast<float>((radius - 15) * (radius - 15));
      if (blob && k >= 11 && under) {
        CHECK(r.state == RoiState::stopped);
        ++covered_seen;
      }
    }
    reinit_seen += e.reinitialised;
    if (k == 12) CHECK(e.stopped >= 3);
  }
  CHECK(covered_seen > 0);
  CHECK(reinit_seen >= 3);
  // After the blob left, (nearly) every ROI is back.
  int active = 0;
  for (const auto& r : tracker.rois()) active += r.state != RoiState::stopped ? 1 : 0;
  CHECK(active >= 28);
  CHECK(max_stopped >= 3);
}

TEST_CASE("TissueTracker: bad frames and total occlusion give lost, never a throw or a non-finite pose",
          "[control][tracking]") {
  Bench b(hal::MotionKind::still);
  b.frame(0);
  TissueTracker tracker(b.camera());
  // Before init.
  CHECK(tracker.update(b.bgr(), b.cloud.cview()).state == TrackState::uninitialised);
  // A frame without tissue cannot be initialised.
  cv::Mat grey(576, 720, CV_8UC3, cv::Scalar(128, 128, 128));
  const ImageView<const std::uint8_t> gv(grey.data, 720, 576, static_cast<std::ptrdiff_t>(grey.step), 3);
  const auto no_tissue = tracker.init(gv, b.cloud.cview());
  CHECK(no_tissue.state == TrackState::lost);
  CHECK_THAT(no_tissue.reason, Catch::Contains("distinctive tissue ROIs"));
  REQUIRE(tracker.init(b.bgr(), b.cloud.cview()).state == TrackState::tracking);
  // Mismatched and empty frames.
  Image<float> small_cloud(100, 100, 3);
  auto e = tracker.update(b.bgr(), small_cloud.cview());
  CHECK(e.state == TrackState::lost);
  CHECK_THAT(e.reason, Catch::Contains("does not match"));
  CHECK_FALSE(e.T_now_init);
  CHECK(tracker.update(ImageView<const std::uint8_t>(), b.cloud.cview()).state == TrackState::lost);
  // A NaN cloud: no 3-D points, no pose.
  Image<float> nan_cloud(720, 576, 3);
  for (int y = 0; y < 576; ++y)
    for (int x = 0; x < 720 * 3; ++x) nan_cloud.row(y)[x] = std::numeric_limits<float>::quiet_NaN();
  b.frame(1);
  e = tracker.update(b.bgr(), nan_cloud.cview());
  CHECK(e.state == TrackState::lost);
  CHECK_FALSE(e.T_now_init);
  CHECK_THAT(e.reason, Catch::Contains("3-D point"));
  // Everything covered: lost; uncovered again: the ROIs come back through re-initialisation.
  b.frame(2);
  cv::rectangle(b.pair.left, cv::Rect(0, 0, 720, 576), cv::Scalar(120, 125, 128), cv::FILLED);
  e = tracker.update(b.bgr(), b.cloud.cview());
  CHECK(e.state == TrackState::lost);
  CHECK_FALSE(e.T_now_init);
  CHECK(e.stopped == 30);
  int back = 0;
  for (int k = 3; k < 8; ++k) {
    b.frame(k);
    e = tracker.update(b.bgr(), b.cloud.cview());
    back = std::max(back, e.active);
    if (e.T_now_init) CHECK(e.T_now_init->matrix().allFinite());
  }
  CHECK(back >= 25);
  CHECK(e.state == TrackState::tracking);
  CHECK_THROWS_AS(TissueTracker(b.camera(), TissueTrackerParams{.rois = 2}), std::invalid_argument);
}

TEST_CASE("TissueTracker: the stereo depth refinement removes a disparity bias towards whole pixels",
          "[control][tracking]") {
  // The cloud from the rendered disparity with an S-shaped bias of +-0.15 px towards whole pixels
  // (ELAS's parabola has one), then tracked once from that cloud and once with the ROI depths
  // refined on the rendered grey pair.
  Bench b(hal::MotionKind::free_form, 0.0, 5);
  TissueTracker plain(b.camera()), refined(b.camera());
  cv::Mat gl, gr;
  auto biased_frame = [&](int k) {
    b.frame(k);
    cv::Mat d = b.pair.disparity_left_px.clone();
    for (int y = 0; y < d.rows; ++y) {
      auto* row = d.ptr<float>(y);
      for (int x = 0; x < d.cols; ++x) {
        const float f = row[x] - std::floor(row[x]);
        if (std::isfinite(row[x])) row[x] = std::floor(row[x]) + f - 0.15f * std::sin(6.2831853f * f);
      }
    }
    kernels::reproject(ImageView<const float>(d.ptr<float>(), d.cols, d.rows, static_cast<std::ptrdiff_t>(d.step)),
                       b.camera(), b.cloud.view());
    cv::cvtColor(b.pair.left, gl, cv::COLOR_BGR2GRAY);
    cv::cvtColor(b.pair.right, gr, cv::COLOR_BGR2GRAY);
  };
  auto grey = [](const cv::Mat& m) {
    return ImageView<const std::uint8_t>(m.data, m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step));
  };
  biased_frame(0);
  REQUIRE(plain.init(b.bgr(), b.cloud.cview()).state == TrackState::tracking);
  const auto init = refined.init(b.bgr(), b.cloud.cview(), {grey(gl), grey(gr)});
  INFO(init.reason);
  REQUIRE(init.state == TrackState::tracking);
  double sum_plain = 0, sum_refined = 0;
  const int frames = 30;
  for (int k = 1; k <= frames; ++k) {
    biased_frame(k);
    const auto ep = plain.update(b.bgr(), b.cloud.cview());
    const auto er = refined.update(b.bgr(), b.cloud.cview(), {grey(gl), grey(gr)});
    REQUIRE(ep.T_now_init);
    REQUIRE(er.T_now_init);
    CHECK(er.state == TrackState::tracking);
    sum_plain += pose_error(b.truth(k), *ep.T_now_init).rotation_rad;
    sum_refined += pose_error(b.truth(k), *er.T_now_init).rotation_rad;
  }
  const double mean_plain = rad_to_deg(sum_plain / frames), mean_refined = rad_to_deg(sum_refined / frames);
  INFO("mean rotation error: " << mean_plain << " deg from the biased cloud, " << mean_refined << " deg refined");
  // Measured: 0.27 deg from the biased cloud, 0.11 deg refined (0.16 deg while a refinement could
  // move 1.5 px from the cloud's disparity: the rendered views' shading differs between the eyes,
  // which the zero-mean alignment does not remove, and one ROI's refinement settled 0.5-0.6 px off).
  CHECK(mean_refined < 0.7 * mean_plain);
  CHECK(mean_refined < 0.2);
  // A grey pair that does not match the frame is refused with a reason.
  const cv::Mat small(100, 100, CV_8U, cv::Scalar(0));
  const auto bad = refined.update(b.bgr(), b.cloud.cview(), {grey(small), grey(gr)});
  CHECK(bad.state == TrackState::lost);
  CHECK(bad.reason.find("grey image for the depth refinement") != std::string::npos);
}

TEST_CASE("TissueTracker: an ROI whose depth is 1.4 mm off is left out of the pose", "[control][tracking]") {
  // An occluder's edge beside an ROI fattens the stereo depth of its window towards the camera (the
  // bench's in-hand scan, seed 1: one ROI 1.4-1.5 mm closer than the surface for 0.8 s, which the
  // 1.5 mm inlier threshold kept: 2-5.6 deg of rotation error). Here one ROI's cloud window is moved
  // 1.4 mm towards the camera from frame 5 on.
  auto run = [](double threshold_m, bool& excluded) {
    Bench b(hal::MotionKind::free_form);
    TissueTrackerParams p;
    p.ransac.inlier_threshold_m = threshold_m;
    TissueTracker tracker(b.camera(), p);
    b.frame(0);
    REQUIRE(tracker.init(b.bgr(), b.cloud.cview()).state == TrackState::tracking);
    const std::size_t j = 7;
    REQUIRE(tracker.rois()[j].state == RoiState::active);
    double worst = 0.0;
    excluded = true;
    for (int k = 1; k <= 30; ++k) {
      const kernels::Box box = tracker.rois()[j].box;  // where it was: it moves a pixel or two per frame
      b.frame(k);
      if (k >= 5) {
        const int cx = static_cast<int>(box.x + 0.5f * box.w), cy = static_cast<int>(box.y + 0.5f * box.h);
        for (int y = cy - 12; y <= cy + 12; ++y) {
          for (int x = cx - 12; x <= cx + 12; ++x) b.cloud.at(x, y, 2) -= 1.4e-3f;
        }
      }
      const auto e = tracker.update(b.bgr(), b.cloud.cview());
      REQUIRE(e.T_now_init);
      if (k >= 5 && tracker.rois()[j].state == RoiState::active && tracker.rois()[j].inlier) excluded = false;
      worst = std::max(worst, pose_error(b.truth(k), *e.T_now_init).rotation_rad);
    }
    return rad_to_deg(worst);
  };
  bool excluded_default = false, excluded_loose = false;
  const double worst_default = run(TissueTrackerParams{}.ransac.inlier_threshold_m, excluded_default);
  const double worst_loose = run(1.5e-3, excluded_loose);
  INFO("worst rotation error: " << worst_default << " deg (default threshold), " << worst_loose << " deg (1.5 mm)");
  CHECK(excluded_default);
  CHECK_FALSE(excluded_loose);  // the test means something: the old threshold kept it
  CHECK(worst_default < 0.1);
  CHECK(worst_loose > worst_default);
}
