#include <catch2/catch.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "tracking_fixtures.hpp"
#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/tracking/appearance.hpp"

using namespace ts::kernels;
using ts::test::view_of;

TEST_CASE("bgr_to_hsv is bit-exact with cv::cvtColor over all 2^24 colours, on every target", "[kernels][tracking]") {
  cv::Mat all(4096, 4096, CV_8UC3);
  for (int y = 0; y < 4096; ++y) {
    for (int x = 0; x < 4096; ++x) {
      const int c = y * 4096 + x;
      all.at<cv::Vec3b>(y, x) = {static_cast<std::uint8_t>(c & 255), static_cast<std::uint8_t>((c >> 8) & 255),
                                 static_cast<std::uint8_t>(c >> 16)};
    }
  }
  cv::Mat expect;
  cv::cvtColor(all, expect, cv::COLOR_BGR2HSV);
  cv::Mat got(all.size(), CV_8UC3);
  ts::ImageView<std::uint8_t> gv(got.data, got.cols, got.rows, static_cast<std::ptrdiff_t>(got.step), 3);
  bgr_to_hsv_ref(view_of<std::uint8_t>(all), gv);
  REQUIRE(cv::norm(got, expect, cv::NORM_INF) == 0.0);
  const cv::Mat part = all(cv::Rect(0, 0, 4096, 64));  // every target on a slice
  for (const auto& t : simd_targets()) {
    INFO("target " << t.name);
    const ScopedTarget only(t.id);
    cv::Mat g2(part.size(), CV_8UC3);
    bgr_to_hsv(view_of<std::uint8_t>(part),
               ts::ImageView<std::uint8_t>(g2.data, g2.cols, g2.rows, static_cast<std::ptrdiff_t>(g2.step), 3));
    REQUIRE(cv::norm(g2, expect(cv::Rect(0, 0, 4096, 64)), cv::NORM_INF) == 0.0);
  }
}

TEST_CASE("hsv_mask equals cv::inRange of the HSV image, with and without hue wrap-around", "[kernels][tracking]") {
  const cv::Mat bgr = ts::test::invivo_bgr();
  cv::Mat hsv;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  for (const HsvRange r : {HsvRange{0, 25, 40, 255, 40, 255}, HsvRange{160, 20, 30, 230, 50, 250}}) {
    cv::Mat expect;
    if (r.h_lo <= r.h_hi) {
      cv::inRange(hsv, cv::Scalar(r.h_lo, r.s_lo, r.v_lo), cv::Scalar(r.h_hi, r.s_hi, r.v_hi), expect);
    } else {
      cv::Mat lo, hi;
      cv::inRange(hsv, cv::Scalar(r.h_lo, r.s_lo, r.v_lo), cv::Scalar(179, r.s_hi, r.v_hi), lo);
      cv::inRange(hsv, cv::Scalar(0, r.s_lo, r.v_lo), cv::Scalar(r.h_hi, r.s_hi, r.v_hi), hi);
      expect = lo | hi;
    }
    REQUIRE(cv::countNonZero(expect) > 1000);
    cv::Mat ref(bgr.size(), CV_8UC1);
    hsv_mask_ref(view_of<std::uint8_t>(bgr), r, ts::ImageView<std::uint8_t>(ref.data, ref.cols, ref.rows, ref.step));
    REQUIRE(cv::norm(ref, expect, cv::NORM_INF) == 0.0);
    for (const auto& t : simd_targets()) {
      INFO("target " << t.name);
      const ScopedTarget only(t.id);
      cv::Mat got(bgr.size(), CV_8UC1);
      hsv_mask(view_of<std::uint8_t>(bgr), r, ts::ImageView<std::uint8_t>(got.data, got.cols, got.rows, got.step));
      REQUIRE(cv::norm(got, expect, cv::NORM_INF) == 0.0);
    }
    CHECK(mask_fraction(view_of<std::uint8_t>(expect)) ==
          Approx(cv::countNonZero(expect) / static_cast<double>(expect.total())));
  }
  cv::Mat m(bgr.size(), CV_8UC1);
  CHECK_THROWS_WITH(hsv_mask(view_of<std::uint8_t>(bgr), HsvRange{0, 180, 0, 255, 0, 255},
                             ts::ImageView<std::uint8_t>(m.data, m.cols, m.rows, m.step)),
                    Catch::Contains("h 0..180"));
}

TEST_CASE("histograms: normalised, and their correlation matches cv::compareHist", "[kernels][tracking]") {
  const cv::Mat g = ts::test::invivo_gray();
  const cv::Mat a = g(cv::Rect(200, 200, 20, 25)), b = g(cv::Rect(203, 201, 20, 25)), c = g(cv::Rect(500, 60, 20, 25));
  std::vector<float> ha(32), hb(32), hc(32);
  gray_histogram(view_of<std::uint8_t>(a), ha);
  gray_histogram(view_of<std::uint8_t>(b), hb);
  gray_histogram(view_of<std::uint8_t>(c), hc);
  float sum = 0;
  for (const float v : ha) sum += v;
  CHECK(sum == Approx(1.0f));
  CHECK(histogram_correlation(ha, ha) == Approx(1.0f));
  const int channels = 0, bins = 32;
  const float range[] = {0, 256};
  const float* ranges[] = {range};
  cv::Mat cha, chc;
  cv::calcHist(&a, 1, &channels, cv::Mat(), cha, 1, &bins, ranges);
  cv::calcHist(&c, 1, &channels, cv::Mat(), chc, 1, &bins, ranges);
  CHECK(histogram_correlation(ha, hc) == Approx(cv::compareHist(cha, chc, cv::HISTCMP_CORREL)).margin(1e-5));
  CHECK(histogram_correlation(ha, hb) > histogram_correlation(ha, hc));
  std::vector<float> flat(32, 1.0f / 32);
  CHECK(histogram_correlation(ha, flat) == 0.0f);
  CHECK_THROWS_AS(histogram_correlation(ha, std::vector<float>(16)), std::invalid_argument);
}
