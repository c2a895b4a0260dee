#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <opencv2/features2d.hpp>
#include <opencv2/tracking.hpp>
#include <opencv2/tracking/tracking_legacy.hpp>
#include <random>
#include <vector>

#include "tracking_fixtures.hpp"
#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/tracking/median_flow.hpp"

using namespace ts::kernels;
using ts::test::view_of;
using ts::test::Warp;

namespace {

// 20 x 25 boxes centred on the strongest ORB keypoints, >= 30 px apart and >= 60 px from the border
// (the set-up of ../shared/research/tracking_anchor.md section 4).
std::vector<Box> orb_boxes(const cv::Mat& gray, std::size_t count) {
  std::vector<cv::KeyPoint> kps;
  cv::ORB::create(2000)->detect(gray, kps);
  std::sort(kps.begin(), kps.end(), [](const auto& a, const auto& b) { return a.response > b.response; });
  std::vector<Box> boxes;
  for (const auto& k : kps) {
    if (k.pt.x < 60 || k.pt.y < 60 || k.pt.x > static_cast<float>(gray.cols - 60) ||
        k.pt.y > static_cast<float>(gray.rows - 60)) {
      continue;
    }
    bool far = true;
    for (const auto& b : boxes) far = far && std::hypot(b.x + 10.0f - k.pt.x, b.y + 12.5f - k.pt.y) >= 30.0f;
    if (!far) continue;
    boxes.push_back({k.pt.x - 10.0f, k.pt.y - 12.5f, 20.0f, 25.0f});
    if (boxes.size() == count) break;
  }
  return boxes;
}

double centre_error(const Box& b, const Box& in, const Warp& w, const cv::Size& size) {
  const auto d = [](float v) { return static_cast<double>(v); };
  const cv::Point2d m = w.map(size, {d(in.x) + d(in.w) / 2.0, d(in.y) + d(in.h) / 2.0});
  return std::hypot(d(b.x) + d(b.w) / 2.0 - m.x, d(b.y) + d(b.h) / 2.0 - m.y);
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST_CASE("MedianFlow: on known warps of the in-vivo frame, no worse than OpenCV's legacy MedianFlow",
          "[kernels][tracking]") {
  const cv::Mat bgr = ts::test::invivo_bgr();
  const cv::Mat a = ts::test::invivo_gray();
  const std::vector<Box> boxes = orb_boxes(a, 40);
  REQUIRE(boxes.size() == 40);
  std::mt19937 rng(2026);
  std::uniform_real_distribution<double> t(-4.0, 4.0), rot(-3.0, 3.0);
  MedianFlow mf;
  Pyramid pa(3), pb(3);
  pa.build(view_of<std::uint8_t>(a));
  std::vector<double> ours, theirs;
  int our_fail = 0, their_fail = 0;
  std::vector<MedianFlowResult> out(boxes.size());
  for (int k = 0; k < 8; ++k) {
    const Warp w{rot(rng), 1.0, t(rng), t(rng)};
    const cv::Mat b_bgr = w.apply(bgr);
    cv::Mat b;
    cv::cvtColor(b_bgr, b, cv::COLOR_BGR2GRAY);
    pb.build(view_of<std::uint8_t>(b));
    mf.track(pa, pb, boxes, out);
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      if (!out[i].ok) {
        ++our_fail;
        continue;
      }
      ours.push_back(centre_error(out[i].box, boxes[i], w, a.size()));
      CHECK(out[i].kept >= 3);
      CHECK(out[i].scale == Approx(1.0).margin(0.05));
    }
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      auto tracker = cv::legacy::TrackerMedianFlow::create();
      const auto& in = boxes[i];
      tracker->init(bgr, cv::Rect2d(static_cast<double>(in.x), static_cast<double>(in.y), static_cast<double>(in.w),
                                    static_cast<double>(in.h)));
      cv::Rect2d r;
      if (!tracker->update(b_bgr, r)) {
        ++their_fail;
        continue;
      }
      theirs.push_back(centre_error(
          {static_cast<float>(r.x), static_cast<float>(r.y), static_cast<float>(r.width), static_cast<float>(r.height)},
          in, w, a.size()));
    }
  }
  const double ours_med = median(ours), theirs_med = median(theirs);
  INFO("ours median EPE " << ours_med << " px (" << our_fail << " failures), OpenCV " << theirs_med << " px ("
                          << their_fail << " failures)");
  WARN("ours median EPE " << ours_med << " px (" << our_fail << " failures), OpenCV " << theirs_med << " px ("
                          << their_fail << " failures)");
  CHECK(ours_med <= theirs_med);
  CHECK(our_fail <= their_fail);
  CHECK(ours_med < 0.15);
}

TEST_CASE("MedianFlow: SIMD and reference kernels give the same boxes", "[kernels][tracking]") {
  const cv::Mat a = ts::test::invivo_gray();
  const Warp w{-1.5, 0.98, -6.2, 2.9};
  const cv::Mat b = w.apply(a);
  Pyramid pa(3), pb(3);
  pa.build(view_of<std::uint8_t>(a));
  pb.build(view_of<std::uint8_t>(b));
  const std::vector<Box> boxes = orb_boxes(a, 30);
  MedianFlow mf;
  std::vector<MedianFlowResult> ref(boxes.size()), simd(boxes.size());
  mf.track_ref(pa, pb, boxes, ref);
  for (const auto& t : simd_targets()) {
    INFO("target " << t.name);
    const ScopedTarget only(t.id);
    mf.track(pa, pb, boxes, simd);
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      REQUIRE(simd[i].ok == ref[i].ok);
      CHECK(simd[i].box.x == Approx(ref[i].box.x).margin(0.05));
      CHECK(simd[i].box.y == Approx(ref[i].box.y).margin(0.05));
      CHECK(simd[i].box.w == Approx(ref[i].box.w).margin(0.05));
      CHECK(std::abs(simd[i].kept - ref[i].kept) <= 4);
    }
  }
}

TEST_CASE("MedianFlow: a box over a flat image, off the image or with a bad size fails, without throwing",
          "[kernels][tracking]") {
  cv::Mat a = ts::test::invivo_gray();
  a(cv::Rect(100, 100, 120, 120)).setTo(90);
  Pyramid pa(3);
  pa.build(view_of<std::uint8_t>(a));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<Box> boxes{
      {140, 140, 20, 25}, {-200, 10, 20, 25}, {nan, 10, 20, 25}, {300, 300, 0, 25}, {300, 300, 20, -3}};
  std::vector<MedianFlowResult> out(boxes.size());
  MedianFlow mf;
  mf.track(pa, pa, boxes, out);
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    INFO("box " << i);
    CHECK_FALSE(out[i].ok);
  }
  std::vector<MedianFlowResult> short_out(2);
  CHECK_THROWS_AS(mf.track(pa, pa, boxes, short_out), std::invalid_argument);
  MedianFlowParams bad;
  bad.grid = 1;
  CHECK_THROWS_WITH(MedianFlow(bad), Catch::Contains("grid 1"));
}
