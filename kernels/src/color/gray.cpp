// BGR -> grey: scalar reference and Highway SIMD paths (see ts/kernels/color.hpp).
#include <cstdint>
#include <stdexcept>
#include <string>

#include "ts/kernels/color.hpp"
#include "ts/kernels/dispatch.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "color/gray.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

// foreach_target.h re-includes this file once per target: target-independent code is guarded.
#ifndef TS_KERNELS_GRAY_CONSTANTS_
#define TS_KERNELS_GRAY_CONSTANTS_
namespace ts::kernels::gray_detail {
inline constexpr std::uint32_t kB = 3735, kG = 19235, kR = 9798, kRound = 1u << 14, kShift = 15;
}  // namespace ts::kernels::gray_detail
#endif

HWY_BEFORE_NAMESPACE();
namespace ts::kernels::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// static: file-local, one per target, reached only through HWY_EXPORT below.
static void BgrToGrayRows(const std::uint8_t* src, std::ptrdiff_t src_stride, std::uint8_t* dst,
                          std::ptrdiff_t dst_stride, int width, int height) {
  using namespace gray_detail;
  const hn::ScalableTag<std::int32_t> d32;
  const hn::Rebind<std::uint8_t, decltype(d32)> d8;  // one byte per 32-bit lane
  const int n = static_cast<int>(hn::Lanes(d32));
  const auto cb = hn::Set(d32, static_cast<std::int32_t>(kB));
  const auto cg = hn::Set(d32, static_cast<std::int32_t>(kG));
  const auto cr = hn::Set(d32, static_cast<std::int32_t>(kR));
  const auto round = hn::Set(d32, static_cast<std::int32_t>(kRound));
  for (int y = 0; y < height; ++y) {
    const std::uint8_t* s = src + y * src_stride;
    std::uint8_t* o = dst + y * dst_stride;
    int x = 0;
    for (; x + n <= width; x += n) {
      hn::Vec<decltype(d8)> b, g, r;
      hn::LoadInterleaved3(d8, s + 3 * x, b, g, r);
      auto acc = hn::Add(hn::Mul(hn::PromoteTo(d32, b), cb), round);
      acc = hn::Add(hn::Mul(hn::PromoteTo(d32, g), cg), acc);
      acc = hn::Add(hn::Mul(hn::PromoteTo(d32, r), cr), acc);
      hn::StoreU(hn::DemoteTo(d8, hn::ShiftRight<kShift>(acc)), d8, o + x);
    }
    for (; x < width; ++x) {  // tail: the same arithmetic as the reference
      const std::uint32_t v = kB * s[3 * x] + kG * s[3 * x + 1] + kR * s[3 * x + 2] + kRound;
      o[x] = static_cast<std::uint8_t>(v >> kShift);
    }
  }
}

}  // namespace ts::kernels::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace ts::kernels {
HWY_EXPORT(BgrToGrayRows);

namespace {
void check_gray_args(const ImageView<const std::uint8_t>& bgr, const ImageView<std::uint8_t>& gray) {
  if (bgr.channels() != 3 || gray.channels() != 1 || bgr.width() != gray.width() || bgr.height() != gray.height()) {
    throw std::invalid_argument(
        "bgr_to_gray: expected a 3-channel source and a 1-channel destination of the same "
        "size, got " +
        std::to_string(bgr.width()) + "x" + std::to_string(bgr.height()) + "x" + std::to_string(bgr.channels()) +
        " -> " + std::to_string(gray.width()) + "x" + std::to_string(gray.height()) + "x" +
        std::to_string(gray.channels()));
  }
}
}  // namespace

void bgr_to_gray_ref(ImageView<const std::uint8_t> bgr, ImageView<std::uint8_t> gray) {
  using namespace gray_detail;
  check_gray_args(bgr, gray);
  for (int y = 0; y < bgr.height(); ++y) {
    const std::uint8_t* s = bgr.row(y);
    std::uint8_t* o = gray.row(y);
    for (int x = 0; x < bgr.width(); ++x) {
      const std::uint32_t v = kB * s[3 * x] + kG * s[3 * x + 1] + kR * s[3 * x + 2] + kRound;
      o[x] = static_cast<std::uint8_t>(v >> kShift);
    }
  }
}

void bgr_to_gray(ImageView<const std::uint8_t> bgr, ImageView<std::uint8_t> gray) {
  if (reference_forced()) {
    bgr_to_gray_ref(bgr, gray);
    return;
  }
  check_gray_args(bgr, gray);
  if (bgr.empty()) {
    return;
  }
  HWY_DYNAMIC_DISPATCH(BgrToGrayRows)
  (bgr.data(), bgr.stride_bytes(), gray.data(), gray.stride_bytes(), bgr.width(), bgr.height());
}

}  // namespace ts::kernels
#endif  // HWY_ONCE
