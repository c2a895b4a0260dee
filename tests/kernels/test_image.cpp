#include <catch2/catch.hpp>
#include <cstdint>
#include <stdexcept>

#include "ts/core/image.hpp"

using ts::Image;
using ts::ImageView;

TEST_CASE("ImageView addresses rows through the byte stride", "[core][image]") {
  // A 5x3 float image inside a buffer with 8 floats per row (3 floats of padding).
  float buf[3 * 8] = {};
  for (int i = 0; i < 24; ++i) {
    buf[i] = static_cast<float>(i);
  }
  ImageView<float> v(buf, 5, 3, 8 * sizeof(float));
  CHECK(v.stride_elements() == 8);
  CHECK(v.row_elements() == 5);
  CHECK(v.row(1) == buf + 8);
  CHECK(v.at(4, 2) == 20.0f);
  CHECK(v.row_span(2).size() == 5);
  CHECK(v.row_span(2).back() == 20.0f);

  SECTION("sub-views share memory and stride") {
    auto s = v.sub(1, 1, 3, 2);
    CHECK(s.width() == 3);
    CHECK(s.height() == 2);
    CHECK(s.stride_bytes() == v.stride_bytes());
    CHECK(&s.at(0, 0) == &v.at(1, 1));
    CHECK(s.at(2, 1) == 19.0f);
    s.at(0, 0) = -1.0f;
    CHECK(buf[9] == -1.0f);
  }
  SECTION("sub-view outside the image is refused") {
    CHECK_THROWS_AS(v.sub(3, 0, 3, 1), std::out_of_range);
    CHECK_THROWS_AS(v.sub(0, 2, 1, 2), std::out_of_range);
    CHECK_THROWS_AS(v.sub(-1, 0, 1, 1), std::out_of_range);
    CHECK(v.sub(5, 3, 0, 0).empty());
  }
  SECTION("a mutable view converts to a read-only one") {
    ImageView<const float> c = v;
    CHECK(c.data() == v.data());
    CHECK(c.same_shape(v));
  }
}

TEST_CASE("ImageView rejects inconsistent geometry", "[core][image]") {
  std::uint8_t buf[64] = {};
  CHECK_THROWS_AS(ImageView<std::uint8_t>(buf, 10, 2, 9), std::invalid_argument);  // stride < row
  CHECK_THROWS_AS(ImageView<std::uint16_t>(reinterpret_cast<std::uint16_t*>(buf), 4, 2, 9),
                  std::invalid_argument);  // odd stride for 2-byte T
  CHECK_THROWS_AS(ImageView<std::uint8_t>(buf, -1, 2, 16), std::invalid_argument);
  CHECK_THROWS_AS(ImageView<std::uint8_t>(nullptr, 4, 4, 4), std::invalid_argument);
  CHECK_THROWS_AS(ImageView<std::uint8_t>(buf, 4, 2, 11, 3), std::invalid_argument);  // 3 channels need 12 bytes
  CHECK_NOTHROW(ImageView<std::uint8_t>(buf, 4, 2, 12, 3));
  CHECK_NOTHROW(ImageView<std::uint8_t>(nullptr, 0, 0, 0));
}

TEST_CASE("Image rows are aligned and padded for full-vector access", "[core][image]") {
  for (const int width : {1, 7, 63, 64, 65, 720}) {
    for (const int channels : {1, 3}) {
      Image<std::uint8_t> img(width, 5, channels);
      const auto row_bytes = static_cast<std::ptrdiff_t>(width) * channels;
      INFO("width " << width << " channels " << channels);
      CHECK(img.stride_bytes() % static_cast<std::ptrdiff_t>(ts::kImageAlignment) == 0);
      CHECK(img.stride_bytes() >= row_bytes + static_cast<std::ptrdiff_t>(ts::kImageRowPaddingBytes));
      for (int y = 0; y < img.height(); ++y) {
        CHECK(reinterpret_cast<std::uintptr_t>(img.row(y)) % ts::kImageAlignment == 0);
      }
      // The padding of the last row is inside the allocation (ASan would catch an overrun here).
      std::uint8_t* last = img.row(img.height() - 1);
      for (std::size_t i = 0; i < ts::kImageRowPaddingBytes; ++i) {
        last[row_bytes + static_cast<std::ptrdiff_t>(i)] = 0xAB;
      }
      CHECK(img.at(width - 1, 4, channels - 1) == 0);
    }
  }
  Image<float> f(17, 3);
  CHECK(f.stride_bytes() == ts::padded_stride_bytes(17, sizeof(float)));
  CHECK(f.view().stride_elements() * static_cast<std::ptrdiff_t>(sizeof(float)) == f.stride_bytes());
}

TEST_CASE("Image is zeroed, movable and copied only explicitly", "[core][image]") {
  Image<std::int16_t> a(9, 4);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 9; ++x) {
      CHECK(a.at(x, y) == 0);
      a.at(x, y) = static_cast<std::int16_t>(100 * y + x);
    }
  }
  Image<std::int16_t> b = a.clone();
  b.at(3, 2) = -7;
  CHECK(a.at(3, 2) == 203);
  CHECK(b.at(8, 3) == 308);

  Image<std::int16_t> c = std::move(b);
  CHECK(c.at(3, 2) == -7);
  CHECK(c.width() == 9);

  c.reset(2, 2);
  CHECK(c.at(1, 1) == 0);
  CHECK_THROWS_AS(c.reset(-2, 2), std::invalid_argument);

  Image<std::uint8_t> empty;
  CHECK(empty.empty());
  CHECK(empty.view().empty());
  Image<std::uint8_t> zero_rows(5, 0);
  CHECK(zero_rows.empty());
}
