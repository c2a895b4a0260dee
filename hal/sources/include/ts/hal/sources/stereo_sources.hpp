// Stereo sources for deployment and offline work: hal::StereoCamera backends over V4L2 devices,
// video files, image sequences and scan recordings, chosen by one spec string (the CLI's --stereo):
//
//   v4l2:DEV[,DEV2]       two devices (left, right), or one side-by-side device (left half, right
//                         half); OpenCV VideoCapture with the V4L2 backend; a capture thread fills a
//                         bounded queue that drops the oldest pair (counted in dropped()) rather than
//                         growing; capture_ns is the monotonic clock when both images were grabbed
//   video:FILE[,FILE2]    a side-by-side video file, or two files; capture_ns from the stream's
//                         timestamps (CAP_PROP_POS_MSEC), sequence = frame number
//   images:LEFT,RIGHT     two printf patterns with one integer conversion (left_%04d.png); frames
//                         from the first index found (0 or 1) until the first one missing;
//                         capture_ns = index / rate
//   record:FILE           the stereo pairs of a `scan --record` recording (rectified, with the
//                         rectified camera from its metadata), their recorded sequence and times
//
// Files end with grab() returning deactivate ("end of ..."). Device and file problems are
// reported by configure() as Status errors naming the device or file and what to do.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "ts/hal/stereo_camera.hpp"
#include "ts/kernels/geometry/cloud.hpp"

namespace ts::hal::sources {

/// A bounded FIFO for capture threads: push() drops the oldest item when full and counts it; pop()
/// waits up to a timeout. Thread-safe (one producer, one consumer).
template <typename T>
class DropOldestQueue {
 public:
  explicit DropOldestQueue(std::size_t capacity) : capacity_(capacity == 0 ? 1 : capacity) {}
  void push(T item) {
    {
      std::lock_guard lock(m_);
      if (items_.size() == capacity_) {
        items_.pop_front();
        ++dropped_;
      }
      items_.push_back(std::move(item));
    }
    cv_.notify_one();
  }
  /// false on timeout, or when closed and empty.
  bool pop(T& out, std::int64_t timeout_ns) {
    std::unique_lock lock(m_);
    if (!cv_.wait_for(lock, std::chrono::nanoseconds(timeout_ns), [&] { return !items_.empty() || closed_; }) ||
        items_.empty()) {
      return false;
    }
    out = std::move(items_.front());
    items_.pop_front();
    return true;
  }
  void close() {
    {
      std::lock_guard lock(m_);
      closed_ = true;
    }
    cv_.notify_all();
  }
  [[nodiscard]] bool closed() const {
    std::lock_guard lock(m_);
    return closed_;
  }
  [[nodiscard]] std::uint64_t dropped() const {
    std::lock_guard lock(m_);
    return dropped_;
  }
  [[nodiscard]] std::size_t size() const {
    std::lock_guard lock(m_);
    return items_.size();
  }

 private:
  std::size_t capacity_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::deque<T> items_;
  std::uint64_t dropped_ = 0;
  bool closed_ = false;
};

struct StereoSourceOptions {
  std::size_t queue_pairs = 4;  ///< v4l2: pairs buffered before the oldest is dropped
  double rate_hz = 25.0;        ///< images: the rate the timestamps assume
  int width_px = 0;             ///< v4l2: the size to ask each device for (0: its default)
  int height_px = 0;
  bool rectified = false;  ///< the pairs are rectified already (recordings always are)
};

/// What a spec names, parsed (throws io::InputError for an unknown kind or a malformed spec).
struct StereoSourceSpec {
  std::string kind;    ///< v4l2, video, images, record
  std::string first;   ///< device, file or left pattern
  std::string second;  ///< second device / file / right pattern; empty for side by side
};
[[nodiscard]] StereoSourceSpec parse_stereo_source(const std::string& spec);

/// A StereoCamera that may also know its rectified geometry (recordings do).
class StereoSource : public StereoCamera {
 public:
  /// The rectified left camera, when the source carries it.
  [[nodiscard]] virtual std::optional<kernels::RectifiedCamera> rectified_camera() const { return std::nullopt; }
};

/// The backend for `spec`, unconfigured (configure() opens it). Throws io::InputError for a
/// malformed spec.
[[nodiscard]] std::unique_ptr<StereoSource> open_stereo_source(const std::string& spec,
                                                               const StereoSourceOptions& options = {});

}  // namespace ts::hal::sources
