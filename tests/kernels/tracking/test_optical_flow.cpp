#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "tracking_fixtures.hpp"
#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/tracking/optical_flow.hpp"

using namespace ts::kernels;
using ts::test::view_of;
using ts::test::Warp;

namespace {

// The level as a cv::Mat header (no copy).
cv::Mat level_mat(const PyramidLevel& l) {
  return cv::Mat(l.image.height(), l.image.width(), CV_8UC1, const_cast<std::uint8_t*>(l.image.data()),
                 static_cast<std::size_t>(l.image.stride_bytes()));
}

std::vector<Point2f> textured_points(const cv::Mat& gray, int count, int margin) {
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(gray, corners, count * 4, 0.01, 8);
  std::vector<Point2f> out;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> frac(0.0f, 1.0f);
  for (const auto& c : corners) {
    if (c.x < static_cast<float>(margin) || c.y < static_cast<float>(margin) ||
        c.x > static_cast<float>(gray.cols - margin) || c.y > static_cast<float>(gray.rows - margin)) {
      continue;
    }
    out.push_back({c.x + frac(rng) - 0.5f, c.y + frac(rng) - 0.5f});  // sub-pixel starting points
    if (static_cast<int>(out.size()) == count) break;
  }
  return out;
}

}  // namespace

TEST_CASE("Pyramid: levels equal cv::pyrDown and gradients equal cv::Scharr, on every target", "[kernels][tracking]") {
  const cv::Mat gray = ts::test::invivo_gray();
  Pyramid ref(4);
  ref.build_ref(view_of<std::uint8_t>(gray));
  REQUIRE(ref.levels() == 5);
  cv::Mat expect = gray;
  for (int l = 0; l < ref.levels(); ++l) {
    INFO("level " << l);
    if (l > 0)
      cv::pyrDown(expect, expect, cv::Size((expect.cols + 1) / 2, (expect.rows + 1) / 2), cv::BORDER_REFLECT_101);
    const PyramidLevel lv = ref.level(l);
    const cv::Mat got = level_mat(lv);
    REQUIRE(got.size() == expect.size());
    REQUIRE(cv::norm(got, expect, cv::NORM_INF) == 0.0);
    cv::Mat gx, gy;
    cv::Scharr(expect, gx, CV_16S, 1, 0, 1.0, 0.0, cv::BORDER_REFLECT_101);
    cv::Scharr(expect, gy, CV_16S, 0, 1, 1.0, 0.0, cv::BORDER_REFLECT_101);
    for (int y = 0; y < got.rows; y += 3) {
      for (int x = 0; x < got.cols; ++x) {
        REQUIRE(lv.grad_x.at(x, y) == gx.at<std::int16_t>(y, x));
        REQUIRE(lv.grad_y.at(x, y) == gy.at<std::int16_t>(y, x));
      }
    }
    // The border holds reflect-101 copies.
    CHECK(lv.image.data()[-1] == lv.image.at(1, 0));
  }
  // Odd sizes and every SIMD target: bit-exact with the reference, borders included.
  for (const auto& [w, h] : {std::pair{717, 571}, std::pair{101, 67}, std::pair{16, 16}}) {
    cv::Mat crop = gray(cv::Rect(3, 5, w, h)).clone();
    Pyramid expected(3);
    expected.build_ref(view_of<std::uint8_t>(crop));
    for (const auto& t : simd_targets()) {
      INFO("target " << t.name << " size " << w << "x" << h);
      const ScopedTarget only(t.id);
      Pyramid p(3);
      p.build(view_of<std::uint8_t>(crop));
      REQUIRE(p.levels() == expected.levels());
      for (int l = 0; l < p.levels(); ++l) {
        const auto a = p.level(l), b = expected.level(l);
        for (int y = -a.border; y < a.image.height() + a.border; ++y) {
          for (int x = -a.border; x < a.image.width() + a.border; ++x) {
            const std::ptrdiff_t i = y * a.image.stride_elements() + x;
            const std::ptrdiff_t g = y * a.grad_x.stride_elements() + x;
            REQUIRE(a.image.data()[i] == b.image.data()[i]);
            REQUIRE(a.grad_x.data()[g] == b.grad_x.data()[g]);
            REQUIRE(a.grad_y.data()[g] == b.grad_y.data()[g]);
          }
        }
      }
    }
  }
}

TEST_CASE("Pyramid: bad frames are refused with the size in the message", "[kernels][tracking]") {
  Pyramid p(3);
  ts::Image<std::uint8_t> small(15, 40);
  CHECK_THROWS_WITH(p.build(small.cview()), Catch::Contains("15x40x1"));
  CHECK(p.empty());
  ts::Image<std::uint8_t> bgr(64, 64, 3);
  CHECK_THROWS_AS(p.build(bgr.cview()), std::invalid_argument);
  CHECK_THROWS_AS(Pyramid(9), std::invalid_argument);
  CHECK_THROWS_AS(Pyramid(3, 4), std::invalid_argument);
}

TEST_CASE("lucas_kanade: recovers known warps of the in-vivo frame; SIMD agrees with the reference",
          "[kernels][tracking]") {
  const cv::Mat a = ts::test::invivo_gray();
  const Warp warp{2.0, 1.02, 5.3, -3.7};
  const cv::Mat b = warp.apply(a);
  Pyramid pa(3), pb(3);
  pa.build(view_of<std::uint8_t>(a));
  pb.build(view_of<std::uint8_t>(b));
  const std::vector<Point2f> from = textured_points(a, 300, 40);
  REQUIRE(from.size() == 300);
  LucasKanadeParams params;
  std::vector<Point2f> ref_to(from.size());
  std::vector<std::uint8_t> ref_ok(from.size());
  lucas_kanade_ref(pa, pb, from, ref_to, ref_ok, params);
  std::vector<double> err;
  for (std::size_t i = 0; i < from.size(); ++i) {
    if (!ref_ok[i]) continue;
    const cv::Point2d m = warp.map(a.size(), {static_cast<double>(from[i].x), static_cast<double>(from[i].y)});
    err.push_back(std::hypot(static_cast<double>(ref_to[i].x) - m.x, static_cast<double>(ref_to[i].y) - m.y));
  }
  REQUIRE(err.size() >= 290);
  std::sort(err.begin(), err.end());
  CHECK(err[err.size() / 2] < 0.1);
  CHECK(err[err.size() * 9 / 10] < 0.3);

  FlowWorkspace ws;
  for (const auto& t : simd_targets()) {
    INFO("target " << t.name);
    const ScopedTarget only(t.id);
    std::vector<Point2f> to(from.size());
    std::vector<std::uint8_t> ok(from.size());
    lucas_kanade(pa, pb, from, to, ok, params, ws);
    std::size_t agree = 0;
    for (std::size_t i = 0; i < from.size(); ++i) {
      if (ok[i] != ref_ok[i]) continue;
      ++agree;
      if (ok[i]) {
        REQUIRE(std::abs(to[i].x - ref_to[i].x) < 1e-3f);
        REQUIRE(std::abs(to[i].y - ref_to[i].y) < 1e-3f);
      }
    }
    CHECK(agree == from.size());
  }
}

TEST_CASE("lucas_kanade: flat windows, points off the image and non-finite points are lost", "[kernels][tracking]") {
  ts::Image<std::uint8_t> flat(64, 64);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) flat.at(x, y) = 100;
  Pyramid p(2), q(2);
  p.build(flat.cview());
  q.build(flat.cview());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<Point2f> from{{32, 32}, {-40, 10}, {nan, 5}, {10, std::numeric_limits<float>::infinity()}};
  FlowWorkspace ws;
  for (const bool reference : {true, false}) {
    std::vector<Point2f> to(from.size());
    std::vector<std::uint8_t> ok(from.size(), 7);
    if (reference) {
      lucas_kanade_ref(p, q, from, to, ok, {});
    } else {
      lucas_kanade(p, q, from, to, ok, {}, ws);
    }
    for (std::size_t i = 0; i < from.size(); ++i) CHECK(ok[i] == 0);
  }
  std::vector<Point2f> to(2);
  std::vector<std::uint8_t> ok(3);
  CHECK_THROWS_AS(lucas_kanade(p, q, from, to, ok, {}, ws), std::invalid_argument);
  Pyramid empty(2);
  std::vector<Point2f> to4(4);
  std::vector<std::uint8_t> ok4(4);
  CHECK_THROWS_WITH(lucas_kanade(p, empty, from, to4, ok4, {}, ws), Catch::Contains("empty"));
  LucasKanadeParams even;
  even.window = 8;
  CHECK_THROWS_WITH(lucas_kanade(p, q, from, to4, ok4, even, ws), Catch::Contains("window 8"));
}

TEST_CASE("patch_ncc: 1 for the same texture, -1 for its negative, 0 for flat; SIMD equals the reference",
          "[kernels][tracking]") {
  const cv::Mat a = ts::test::invivo_gray();
  cv::Mat neg = 255 - a;
  Pyramid pa(0), pn(0);
  pa.build(view_of<std::uint8_t>(a));
  pn.build(view_of<std::uint8_t>(neg));
  std::vector<Point2f> pts = textured_points(a, 64, 20);
  pts.push_back({-30.0f, 5.0f});  // off the image
  std::vector<float> same(pts.size()), inv(pts.size());
  patch_ncc_ref(pa, pa, pts, pts, 9, same);
  patch_ncc_ref(pa, pn, pts, pts, 9, inv);
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    CHECK(same[i] == Approx(1.0f).margin(1e-4));
    CHECK(inv[i] == Approx(-1.0f).margin(1e-4));
  }
  CHECK(same.back() == 0.0f);
  FlowWorkspace ws;
  std::vector<Point2f> shifted = pts;
  for (auto& p : shifted) p.x += 1.3f;
  std::vector<float> expect(pts.size());
  patch_ncc_ref(pa, pa, pts, shifted, 11, expect);
  for (const auto& t : simd_targets()) {
    INFO("target " << t.name);
    const ScopedTarget only(t.id);
    std::vector<float> got(pts.size());
    patch_ncc(pa, pa, pts, shifted, 11, got, ws);
    for (std::size_t i = 0; i < pts.size(); ++i) REQUIRE(got[i] == Approx(expect[i]).margin(1e-4));
  }
}
