// hal::StereoCamera: the stereo endoscope, delivering timestamped left/right pairs.
//
// Frames: C = the left camera (rectified frame when `rectified`); images are 8-bit BGR,
// interleaved, at the size in CameraInfo (720x576 for the dVRK endoscope used in the paper).
// Backends: hal/mock renderer, V4L2 devices, video files, image sequences, recordings.
// Lifecycle: configure() opens the device and fixes the geometry (inactive); activate() starts
// streaming; grab() is valid only while active.
#pragma once

#include <cstdint>
#include <string>

#include "ts/core/image.hpp"
#include "ts/core/status.hpp"
#include "ts/hal/lifecycle.hpp"

namespace ts::hal {

struct CameraInfo {
  int width_px = 0;
  int height_px = 0;
  double rate_hz = 0.0;
  bool rectified = false;  ///< true: pairs are already rectified and undistorted
  std::string source;      ///< human-readable origin ("mock seed 1", "/dev/video0", a file)
};

/// A pair owned by the caller: grab() copies into these preallocated images (sizes from info()).
struct StereoFrame {
  Image<std::uint8_t> left;     ///< 3 channels (BGR)
  Image<std::uint8_t> right;    ///< 3 channels (BGR)
  std::int64_t capture_ns = 0;  ///< Clock time at which the images were exposed (not delivered)
  std::uint64_t sequence = 0;   ///< increments per captured pair; gaps mean dropped pairs
  bool rectified = false;
};

class StereoCamera : public Device {
 public:
  [[nodiscard]] virtual Status configure() = 0;
  /// Valid after configure().
  [[nodiscard]] virtual CameraInfo info() const = 0;
  /// Waits up to timeout_ns for the next pair and copies it into `out` (whose images must have the
  /// geometry of info()). error: timeout or wrong buffer geometry; deactivate: the stream ended or
  /// the device is gone.
  [[nodiscard]] virtual Status grab(StereoFrame& out, std::int64_t timeout_ns) noexcept = 0;
  /// Pairs dropped so far because the consumer was slower than the camera.
  [[nodiscard]] virtual std::uint64_t dropped() const noexcept = 0;
};

}  // namespace ts::hal
