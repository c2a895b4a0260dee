// hal::UltrasoundSource: timestamped B-mode frames from the pick-up probe.
//
// Image: 8-bit grey, the B-mode region only (cropped by the backend), column 0 at the probe's
// first element, row 0 at the probe face, depth increasing downwards. Pixel spacing in metres.
// A frame without probe-tissue contact is fully black (the paper's Fig. 6).
// Backends: hal/mock (volume-sampled simulation), V4L2 frame grabber, video file, recordings.
#pragma once

#include <cstdint>
#include <string>

#include "ts/core/image.hpp"
#include "ts/core/status.hpp"
#include "ts/hal/lifecycle.hpp"

namespace ts::hal {

struct UltrasoundInfo {
  int width_px = 0;
  int height_px = 0;
  double lateral_spacing_m = 0.0;  ///< metres per column
  double axial_spacing_m = 0.0;    ///< metres per row (depth)
  double rate_hz = 0.0;
  std::string source;
};

struct UltrasoundFrame {
  Image<std::uint8_t> image;  ///< 1 channel, geometry of UltrasoundInfo
  std::int64_t capture_ns = 0;
  std::uint64_t sequence = 0;
};

class UltrasoundSource : public Device {
 public:
  [[nodiscard]] virtual Status configure() = 0;
  [[nodiscard]] virtual UltrasoundInfo info() const = 0;
  /// Waits up to timeout_ns for the next frame; same outcomes as StereoCamera::grab.
  [[nodiscard]] virtual Status grab(UltrasoundFrame& out, std::int64_t timeout_ns) noexcept = 0;
};

}  // namespace ts::hal
