#include <catch2/catch.hpp>
#include <cstdint>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "ts/kernels/color.hpp"
#include "ts/kernels/dispatch.hpp"

using ts::ImageView;
using namespace ts::kernels;

namespace {

// A BGR view of `width` x `height` inside `storage`, starting `offset` bytes in (misalignment) with
// `extra` bytes of row padding.
ImageView<std::uint8_t> make_bgr(std::vector<std::uint8_t>& storage, int width, int height, int offset, int extra,
                                 std::mt19937& rng) {
  const std::ptrdiff_t stride = 3 * width + extra;
  storage.assign(static_cast<std::size_t>(offset + stride * height + 1), 0);
  std::uniform_int_distribution<int> byte(0, 255);
  for (auto& b : storage) {
    b = static_cast<std::uint8_t>(byte(rng));
  }
  return {storage.data() + offset, width, height, stride, 3};
}

}  // namespace

TEST_CASE("bgr_to_gray: every SIMD target matches the reference bit-exactly", "[kernels][color]") {
  std::mt19937 rng(42);
  const auto targets = simd_targets();
  REQUIRE_FALSE(targets.empty());
  for (const int width : {1, 2, 15, 16, 17, 31, 64, 65, 127, 720}) {
    for (const int offset : {0, 1, 3}) {
      std::vector<std::uint8_t> src_storage;
      const auto src = make_bgr(src_storage, width, 5, offset, offset * 5, rng);
      ts::Image<std::uint8_t> expected(width, 5);
      bgr_to_gray_ref(src, expected);
      for (const auto& t : targets) {
        INFO("target " << t.name << " width " << width << " offset " << offset);
        const ScopedTarget only(t.id);
        // Destination without padding and misaligned by one: the kernel must not write past a row.
        std::vector<std::uint8_t> dst_storage(static_cast<std::size_t>(width * 5 + 2), 0x5A);
        ImageView<std::uint8_t> dst(dst_storage.data() + 1, width, 5, width);
        bgr_to_gray(src, dst);
        for (int y = 0; y < 5; ++y) {
          for (int x = 0; x < width; ++x) {
            REQUIRE(dst.at(x, y) == expected.at(x, y));
          }
        }
        CHECK(dst_storage.front() == 0x5A);
        CHECK(dst_storage.back() == 0x5A);
      }
    }
  }
}

TEST_CASE("bgr_to_gray matches OpenCV's BGR2GRAY on a real endoscope frame", "[kernels][color]") {
  const std::string path = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  REQUIRE_FALSE(bgr.empty());
  REQUIRE(bgr.cols == 720);
  REQUIRE(bgr.rows == 576);
  cv::Mat cv_gray;
  cv::cvtColor(bgr, cv_gray, cv::COLOR_BGR2GRAY);

  const ImageView<const std::uint8_t> src(bgr.data, bgr.cols, bgr.rows, static_cast<std::ptrdiff_t>(bgr.step), 3);
  ts::Image<std::uint8_t> ours(bgr.cols, bgr.rows);
  bgr_to_gray(src, ours);
  int mismatches = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x) {
      mismatches += ours.at(x, y) != cv_gray.at<std::uint8_t>(y, x) ? 1 : 0;
    }
  }
  CHECK(mismatches == 0);
}

TEST_CASE("bgr_to_gray refuses mismatched views before touching memory", "[kernels][color]") {
  ts::Image<std::uint8_t> bgr(8, 4, 3);
  ts::Image<std::uint8_t> gray_small(7, 4);
  ts::Image<std::uint8_t> wrong_channels(8, 4, 3);
  CHECK_THROWS_AS(bgr_to_gray(bgr, gray_small), std::invalid_argument);
  CHECK_THROWS_AS(bgr_to_gray(bgr, wrong_channels), std::invalid_argument);
  CHECK_THROWS_AS(bgr_to_gray_ref(gray_small.cview(), gray_small), std::invalid_argument);
}

TEST_CASE("force_reference routes kernels to the scalar path", "[kernels][dispatch]") {
  CHECK(active_target() != "reference");
  force_reference(true);
  CHECK(reference_forced());
  CHECK(active_target() == "reference");
  ts::Image<std::uint8_t> bgr(33, 2, 3);
  bgr.at(32, 1, 2) = 255;  // pure red
  ts::Image<std::uint8_t> gray(33, 2);
  bgr_to_gray(bgr, gray);
  CHECK(gray.at(32, 1) == 76);  // (9798 * 255 + 16384) >> 15
  force_reference(false);
  CHECK_FALSE(reference_forced());
}
