// Image and map files: loading images with clear errors, Middlebury PFM and PLY point clouds.
#pragma once

#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "ts/core/image.hpp"

namespace ts::io {

/// Loads an image as 8-bit grey (colour is converted with OpenCV's BGR2GRAY). Throws InputError
/// naming the file when it is missing, unreadable or empty.
[[nodiscard]] cv::Mat load_gray(const std::string& path);
/// Loads an image as 8-bit BGR (grey images are expanded). Same errors.
[[nodiscard]] cv::Mat load_bgr(const std::string& path);

/// A read-only view of a continuous or strided 8-bit cv::Mat (its channels interleaved).
[[nodiscard]] ImageView<const std::uint8_t> view_of(const cv::Mat& image);
/// A cv::Mat header over an 8-bit Image (CV_8UC(channels), its stride; no copy).
[[nodiscard]] cv::Mat mat_of(Image<std::uint8_t>& image);
/// A read-only view of a CV_32F single-channel cv::Mat (throws std::invalid_argument otherwise).
[[nodiscard]] ImageView<const float> float_view_of(const cv::Mat& map);

/// Writes an image (PNG, JPEG, ... by extension) with OpenCV. Throws InputError naming the file when
/// it cannot be written.
void write_image(const std::string& path, const cv::Mat& image);

/// Writes a float32 PFM in the Middlebury convention: header exactly "Pf\nW H\n-1.0\n", then
/// little-endian floats, rows bottom to top, +inf where the map is negative (no estimate),
/// nothing after the data. Throws InputError naming the file when it cannot be written.
void write_pfm(const std::string& path, ImageView<const float> map);
/// Reads a PFM written as above (any scale sign; grey only). Throws InputError on malformed files.
[[nodiscard]] Image<float> read_pfm(const std::string& path);

/// One coloured point with its normal, metres, in the left camera frame.
struct CloudPoint {
  float x, y, z;
  float nx, ny, nz;
  std::uint8_t r, g, b;
};
/// Writes a binary_little_endian PLY with float x y z, float nx ny nz, uchar red green blue.
void write_ply(const std::string& path, const CloudPoint* points, std::size_t count);

}  // namespace ts::io
