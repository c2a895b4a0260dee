// Ultrasound sources: hal::UltrasoundSource backends for the ultrasound machine's video output,
// chosen by one spec string (the CLI's --ultrasound):
//
//   v4l2:DEV      a frame grabber (OpenCV VideoCapture with the V4L2 backend); a capture thread
//                 fills a bounded queue that drops the oldest frame (counted) rather than growing;
//                 capture_ns is the monotonic clock at the grab
//   video:FILE    a recorded video of the machine's screen (OpenCV's FFmpeg backend); capture_ns
//                 from the stream's timestamps
//   record:FILE   the ultrasound frames of a `scan --record` recording (already cropped, with the
//                 recording's times)
//
// The B-mode region is cut out of each frame by `crop` (pixels of the grabbed frame; empty: the
// whole frame) and converted to grey; its pixel spacing is the probe's, from the options (the
// grabber cannot know it). Problems opening the device or file, or a crop outside the frames, are
// configure() errors naming them.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "ts/hal/ultrasound_source.hpp"

namespace ts::hal::sources {

struct UltrasoundSourceOptions {
  cv::Rect crop;                      ///< the B-mode region in the grabbed frame; empty: all of it
  double lateral_spacing_m = 0.0002;  ///< metres per column of the cropped image
  double axial_spacing_m = 0.0001;    ///< metres per row
  std::size_t queue_frames = 4;       ///< v4l2: frames buffered before the oldest is dropped
};

/// Parses "X,Y,WxH" (pixels). Throws io::InputError naming the text when malformed.
[[nodiscard]] cv::Rect parse_crop(const std::string& text);

/// The backend for `spec`, unconfigured. Throws io::InputError for a malformed spec.
[[nodiscard]] std::unique_ptr<UltrasoundSource> open_ultrasound_source(const std::string& spec,
                                                                       const UltrasoundSourceOptions& options = {});

}  // namespace ts::hal::sources
