// Colour conversions feeding the vision pipeline (ELAS and MedianFlow run on 8-bit grey).
#pragma once

#include <cstdint>

#include "ts/core/image.hpp"

namespace ts::kernels {

/// BGR (3 interleaved uint8 channels, OpenCV order) to 8-bit grey, ITU-R BT.601 luma in Q15
/// fixed point: Y = (3735 B + 19235 G + 9798 R + 16384) >> 15. Bit-exact with OpenCV 4.6's
/// cv::cvtColor(COLOR_BGR2GRAY) and identical on every SIMD target.
/// Contract: bgr.channels() == 3, gray.channels() == 1, same width and height; any stride, no
/// padding or alignment required. Throws std::invalid_argument otherwise (before touching memory).
void bgr_to_gray(ImageView<const std::uint8_t> bgr, ImageView<std::uint8_t> gray);
/// The scalar reference (the specification of bgr_to_gray).
void bgr_to_gray_ref(ImageView<const std::uint8_t> bgr, ImageView<std::uint8_t> gray);

}  // namespace ts::kernels
