// MarkerTracker on the bench world's rendered KeyDot plate, against the true C_T_M.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "ts/control/marker_tracker.hpp"
#include "ts/hal/mock/bench_world.hpp"

using namespace ts;
using namespace ts::control;
using hal::mock::Label;

namespace {

hal::mock::BenchConfig config(const Pose& C_T_M, double noise = 0.0) {
  hal::mock::BenchConfig c;
  c.motion = {hal::MotionKind::still, hal::Axis::x, 1};
  c.texture = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
  c.render.noise_sigma = noise;
  c.C_T_M = C_T_M;
  return c;
}

// The default probe pose turned by `angle` about `axis` (in M) through the plate's centre, after
// spinning it by `spin` about its normal through the same centre.
Pose turned(const Vec3& axis, double angle_rad, double spin_rad = 0.0) {
  const KeyDot kd;
  const Vec3 centre(6.5 * kd.spacing_m, kd.spacing_m, 0.0);
  return hal::mock::default_camera_T_marker() * make_pose(Mat3::Identity(), centre) *
         make_pose(axis, angle_rad, Vec3::Zero()) * make_pose(Vec3::UnitZ(), spin_rad, Vec3::Zero()) *
         make_pose(Mat3::Identity(), -centre);
}

cv::Mat grey_of(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

cv::Point2d project(const kernels::RectifiedCamera& cam, const Vec3& p) {
  const auto f = static_cast<double>(cam.f_px);
  return {f * p.x() / p.z() + static_cast<double>(cam.cx), f * p.y() / p.z() + static_cast<double>(cam.cy)};
}

ImageView<const std::uint8_t> view(const cv::Mat& g) {
  return {g.data, g.cols, g.rows, static_cast<std::ptrdiff_t>(g.step), 1};
}

// True when every circle centre projects onto the marker (not hidden by the shaft), 25 px inside the
// image (a circle cut by the border is not a circle).
bool fully_visible(const hal::mock::RenderedPair& pair, const Pose& C_T_M, const kernels::RectifiedCamera& cam) {
  const KeyDot kd;
  for (int i = 0; i < KeyDot::kRows; ++i) {
    for (int j = 0; j < KeyDot::kCols; ++j) {
      const cv::Point2d q = project(cam, C_T_M * kd.circle(i, j));
      const int u = static_cast<int>(std::lround(q.x)), v = static_cast<int>(std::lround(q.y));
      if (u < 25 || v < 25 || u >= pair.labels_left.cols - 25 || v >= pair.labels_left.rows - 25) return false;
      if (pair.labels_left.at<std::uint8_t>(v, u) != static_cast<std::uint8_t>(Label::marker)) return false;
    }
  }
  return true;
}

}  // namespace

TEST_CASE("MarkerTracker: noise-free renders up to 60 degrees of tilt, within 0.1 mm / 0.2 deg", "[control][marker]") {
  int tested = 0;
  double worst_t = 0, worst_r = 0;
  for (const double tilt_deg : {0.0, 20.0, 40.0, 55.0, 70.0}) {
    for (const double dir_deg : {0.0, 60.0, 135.0, 220.0, 300.0}) {
      for (const double spin_deg : {0.0, 90.0, 200.0}) {
        if (tilt_deg == 0.0 && dir_deg > 0.0) continue;
        const double d = deg_to_rad(dir_deg);
        // Spin about the plate normal, then tilt about an in-plane axis.
        const Pose pose = turned(Vec3(std::cos(d), std::sin(d), 0.0), deg_to_rad(tilt_deg), deg_to_rad(spin_deg));
        hal::mock::BenchWorld world(config(pose));
        hal::mock::RenderedPair pair;
        world.render(0.0, 0, pair);
        if (!fully_visible(pair, world.marker_pose(0.0), world.config().rig.camera)) continue;
        // The condition: no more than 60 degrees between the plate normal and the view ray.
        const Pose M = world.marker_pose(0.0);
        const Vec3 centre = M * Vec3(6.5 * KeyDot().spacing_m, KeyDot().spacing_m, 0.0);
        const double view_angle = std::acos(std::clamp(M.linear().col(2).dot(-centre.normalized()), -1.0, 1.0));
        if (view_angle > deg_to_rad(60.0)) continue;
        MarkerTracker tracker(world.config().rig.camera);
        const cv::Mat g = grey_of(pair.left);
        const auto e = tracker.update(view(g), 1234);
        INFO("tilt " << tilt_deg << " dir " << dir_deg << " spin " << spin_deg << ": " << e.reason);
        REQUIRE(e.found);
        CHECK(e.capture_ns == 1234);
        CHECK_FALSE(e.windowed);
        const auto err = pose_error(world.marker_pose(0.0), e.C_T_M);
        worst_t = std::max(worst_t, err.translation_m);
        worst_r = std::max(worst_r, err.rotation_rad);
        CHECK(err.translation_m < 0.1e-3);
        CHECK(err.rotation_rad < deg_to_rad(0.2));
        CHECK(e.reprojection_rms_px < 0.3);
        ++tested;
      }
    }
  }
  INFO("worst " << m_to_mm(worst_t) << " mm, " << rad_to_deg(worst_r) << " deg");
  CHECK(tested >= 25);
}

TEST_CASE("MarkerTracker: tracks in a window around the last pose; noise keeps it close", "[control][marker]") {
  hal::mock::BenchWorld world(config(hal::mock::default_camera_T_marker(), 2.0));
  world.set_probe_source([](double t) {
    return turned(Vec3(1, 0.3, 0), deg_to_rad(25.0) * std::sin(t)) *
           make_pose(Mat3::Identity(), Vec3(0.004 * std::sin(2 * t), 0.003 * std::cos(t), 0.0));
  });
  MarkerTracker tracker(world.config().rig.camera);
  hal::mock::RenderedPair pair;
  int windowed = 0;
  for (int k = 0; k < 25; ++k) {
    const double t = 0.04 * k;
    world.render(t, static_cast<std::uint64_t>(k), pair);
    const cv::Mat g = grey_of(pair.left);
    const auto e = tracker.update(view(g), static_cast<std::int64_t>(k) * 40'000'000);
    INFO("frame " << k << ": " << e.reason);
    REQUIRE(e.found);
    windowed += e.windowed ? 1 : 0;
    const auto err = pose_error(world.marker_pose(t), e.C_T_M);
    CHECK(err.translation_m < 0.3e-3);
    CHECK(err.rotation_rad < deg_to_rad(0.6));
  }
  CHECK(windowed == 24);
}

TEST_CASE("MarkerTracker: a partly hidden marker is tracked from the last pose, never found cold",
          "[control][marker]") {
  hal::mock::BenchWorld world(config(hal::mock::default_camera_T_marker()));
  hal::mock::RenderedPair pair;
  world.render(0.0, 0, pair);
  MarkerTracker tracker(world.config().rig.camera);
  cv::Mat g = grey_of(pair.left);
  REQUIRE(tracker.update(view(g), 0).found);
  // Cover the plate's right third with tissue-grey: 21 circles are no longer there.
  const auto& cam = world.config().rig.camera;
  const cv::Point2d q = project(cam, world.marker_pose(0.0) * KeyDot().circle(1, 5));
  const int u = static_cast<int>(q.x), v = static_cast<int>(q.y);
  cv::rectangle(g, cv::Rect(u - 15, v - 40, 80, 80), cv::Scalar(100), cv::FILLED);
  // Tracking: the visible circles, labelled by the last pose, give the pose.
  auto e = tracker.update(view(g), 1);
  INFO(e.reason);
  REQUIRE(e.found);
  CHECK(e.circles_used >= 12);
  CHECK(e.circles_used < 21);
  const auto err = pose_error(world.marker_pose(0.0), e.C_T_M);
  CHECK(err.translation_m < 0.2e-3);
  CHECK(err.rotation_rad < deg_to_rad(0.5));
  // From a cold start the same image is refused (a partial plate is ambiguous without a prior).
  MarkerTracker cold(cam);
  e = cold.update(view(g), 2);
  CHECK_FALSE(e.found);
  CHECK_THAT(e.reason, Catch::Contains("of the 21 circles"));
  // ... unless a prediction stands in for the last pose (the last pose seen moved on by the arm's
  // motion, say, 0.3 mm and 0.3 deg off the truth): then the visible circles are labelled by it.
  {
    MarkerTracker predicted(cam);
    const Pose truth = world.marker_pose(0.0);
    Pose guess = truth;
    guess.translation() += Vec3(0.0002, -0.0002, 0.0001);
    guess.linear() = guess.linear() * Eigen::AngleAxisd(deg_to_rad(0.3), Vec3(1, 1, 0).normalized()).toRotationMatrix();
    predicted.predict(guess);
    const auto ep = predicted.update(view(g), 2);
    INFO(ep.reason);
    REQUIRE(ep.found);
    CHECK(ep.circles_used < 21);
    CHECK(pose_error(truth, ep.C_T_M).translation_m < 0.2e-3);
    // A prediction far off (5 mm) is refused, not mislabelled.
    MarkerTracker wrong(cam);
    Pose far = truth;
    far.translation() += Vec3(0.005, 0.0, 0.0);
    wrong.predict(far);
    const auto ew = wrong.update(view(g), 2);
    CHECK((!ew.found || pose_error(truth, ew.C_T_M).translation_m < 0.2e-3));
  }
  // Most of the plate hidden: too few circles even while tracking.
  cv::Mat g3 = grey_of(pair.left);
  const cv::Point2d q3 = project(cam, world.marker_pose(0.0) * KeyDot().circle(1, 2));
  cv::rectangle(g3, cv::Rect(static_cast<int>(q3.x) - 30, static_cast<int>(q3.y) - 60, 400, 140), cv::Scalar(100),
                cv::FILLED);
  e = tracker.update(view(g3), 3);
  CHECK_FALSE(e.found);
  CHECK_FALSE(e.reason.empty());
  // Nothing but tissue, and an empty view.
  e = tracker.update(view(cv::Mat(576, 720, CV_8UC1, cv::Scalar(90))), 4);
  CHECK_FALSE(e.found);
  e = tracker.update(ImageView<const std::uint8_t>(), 5);
  CHECK_FALSE(e.found);
  CHECK_THAT(e.reason, Catch::Contains("empty"));
  // Found again from a full search.
  const cv::Mat g2 = grey_of(pair.left);
  e = tracker.update(view(g2), 6);
  CHECK(e.found);
  CHECK_FALSE(e.windowed);
}
