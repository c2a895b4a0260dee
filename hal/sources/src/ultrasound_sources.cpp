#include "ts/hal/sources/ultrasound_sources.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <vector>

#include "capture_thread.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/recording.hpp"
#include "ts/io/scan_record.hpp"

namespace ts::hal::sources {
namespace {

/// The common part: lifecycle, crop, grey conversion, copying into the caller's image.
class UsSource : public SourceLifecycle<UltrasoundSource> {
 public:
  UsSource(std::string what, const UltrasoundSourceOptions& o) : what_(std::move(what)), o_(o) {}

  Status configure() override {
    if (const Status s = lifecycle_.can_configure(); !s) return s;
    if (!(o_.lateral_spacing_m > 0.0) || !(o_.axial_spacing_m > 0.0)) {
      return Status::error("%s: the pixel spacings must be positive", what_.c_str());
    }
    cv::Size frame;
    double rate = 0.0;
    try {
      if (const Status s = open(frame, rate); !s.is_ok()) return s;
    } catch (const std::exception& e) {
      return Status::error("%s: %s", what_.c_str(), e.what());
    }
    crop_ = o_.crop.area() > 0 ? o_.crop : cv::Rect(0, 0, frame.width, frame.height);
    if ((crop_ & cv::Rect(0, 0, frame.width, frame.height)) != crop_) {
      return Status::error("%s: the crop %d,%d,%dx%d falls outside its %dx%d frames", what_.c_str(), crop_.x, crop_.y,
                           crop_.width, crop_.height, frame.width, frame.height);
    }
    info_ = {crop_.width, crop_.height, o_.lateral_spacing_m, o_.axial_spacing_m, rate, what_};
    lifecycle_.commit(LifecycleState::inactive);
    return Status::ok();
  }
  [[nodiscard]] UltrasoundInfo info() const override { return info_; }

  Status grab(UltrasoundFrame& out, std::int64_t timeout_ns) noexcept override {
    if (const Status s = lifecycle_.can_read(); !s) return s;
    if (lifecycle_.state() != LifecycleState::active) return Status::error("%s: grab() needs it active", what_.c_str());
    if (out.image.width() != info_.width_px || out.image.height() != info_.height_px || out.image.channels() != 1) {
      return Status::error("%s: the frame buffer must be %dx%d grey", what_.c_str(), info_.width_px, info_.height_px);
    }
    try {
      cv::Mat f;
      std::int64_t t = 0;
      std::uint64_t seq = 0;
      if (const Status s = next(f, t, seq, timeout_ns); !s.is_ok()) return s;
      if (f.cols < crop_.x + crop_.width || f.rows < crop_.y + crop_.height) {
        return Status::error("%s: frame %llu is %dx%d, smaller than the crop", what_.c_str(),
                             static_cast<unsigned long long>(seq), f.cols, f.rows);
      }
      const cv::Mat roi = f(crop_);
      cv::Mat dst = io::mat_of(out.image);  // the caller's buffer: written in place
      if (roi.channels() == 3) {
        cv::cvtColor(roi, dst, cv::COLOR_BGR2GRAY);
      } else if (roi.channels() == 1) {
        roi.copyTo(dst);
      } else {
        return Status::error("%s: frames with %d channels", what_.c_str(), roi.channels());
      }
      out.capture_ns = t;
      out.sequence = seq;
      return Status::ok();
    } catch (const std::exception& e) {
      return Status::error("%s: %s", what_.c_str(), e.what());
    }
  }

 protected:
  virtual Status open(cv::Size& frame, double& rate_hz) = 0;
  virtual Status next(cv::Mat& f, std::int64_t& t, std::uint64_t& seq, std::int64_t timeout_ns) = 0;

  std::string what_;
  UltrasoundSourceOptions o_;
  UltrasoundInfo info_;
  cv::Rect crop_;
};

class UsVideoSource final : public UsSource {
 public:
  UsVideoSource(std::string file, const UltrasoundSourceOptions& o)
      : UsSource("video:" + file, o), file_(std::move(file)) {}

 protected:
  Status open(cv::Size& frame, double& rate) override {
    if (!std::filesystem::is_regular_file(file_))
      return Status::error("%s: no file '%s'", what_.c_str(), file_.c_str());
    if (!cap_.open(file_, cv::CAP_FFMPEG)) {
      return Status::error("%s: '%s' is not a video OpenCV can read (FFmpeg backend)", what_.c_str(), file_.c_str());
    }
    frame = {static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_WIDTH)),
             static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_HEIGHT))};
    rate = cap_.get(cv::CAP_PROP_FPS);
    return Status::ok();
  }
  Status next(cv::Mat& f, std::int64_t& t, std::uint64_t& seq, std::int64_t) override {
    if (!cap_.read(f) || f.empty()) {
      return Status::deactivate("%s: end of the video after %llu frames", what_.c_str(),
                                static_cast<unsigned long long>(frames_));
    }
    const double ms = cap_.get(cv::CAP_PROP_POS_MSEC);
    seq = frames_++;
    t = ms > 0.0 || seq == 0 ? static_cast<std::int64_t>(std::llround(ms * 1e6))
                             : static_cast<std::int64_t>(std::llround(static_cast<double>(seq) * 1e9 / info_.rate_hz));
    return Status::ok();
  }

 private:
  std::string file_;
  cv::VideoCapture cap_;
  std::uint64_t frames_ = 0;
};

class UsV4l2Source final : public UsSource {
 public:
  UsV4l2Source(std::string dev, const UltrasoundSourceOptions& o)
      : UsSource("v4l2:" + dev, o),
        dev_(std::move(dev)),
        capture_(o.queue_frames, [this](Frame& f) { return cap_.read(f.image) && !f.image.empty(); }) {}
  ~UsV4l2Source() override { stop(); }

 protected:
  Status open(cv::Size& frame, double& rate) override {
    if (!std::filesystem::exists(dev_)) {
      return Status::error("%s: no device '%s' (is the frame grabber plugged in? `v4l2-ctl --list-devices`)",
                           what_.c_str(), dev_.c_str());
    }
    if (!cap_.open(dev_, cv::CAP_V4L2)) {
      return Status::error("%s: '%s' does not open as a V4L2 capture device (permissions: the video group?)",
                           what_.c_str(), dev_.c_str());
    }
    cap_.set(cv::CAP_PROP_BUFFERSIZE, 1);
    cv::Mat f;
    if (!cap_.read(f) || f.empty()) return Status::error("%s: the device gives no frames", what_.c_str());
    frame = f.size();
    const double fps = cap_.get(cv::CAP_PROP_FPS);
    rate = fps > 0.0 ? fps : 30.0;
    return Status::ok();
  }
  Status start() override {
    capture_.start();
    return Status::ok();
  }
  void stop() noexcept override { capture_.stop(); }
  Status next(cv::Mat& f, std::int64_t& t, std::uint64_t& seq, std::int64_t timeout_ns) override {
    Frame fr;
    if (!capture_.queue().pop(fr, timeout_ns)) {
      if (capture_.queue().closed()) return Status::deactivate("%s: the grabber stopped giving frames", what_.c_str());
      return Status::error("%s: no frame within %.0f ms", what_.c_str(), 1e-6 * static_cast<double>(timeout_ns));
    }
    f = std::move(fr.image);
    t = fr.t;
    seq = fr.seq;
    return Status::ok();
  }

 private:
  struct Frame {
    cv::Mat image;
    std::int64_t t = 0;
    std::uint64_t seq = 0;
  };
  std::string dev_;
  cv::VideoCapture cap_;
  CaptureThread<Frame> capture_;
};

class UsRecordingSource final : public UsSource {
 public:
  UsRecordingSource(std::string file, const UltrasoundSourceOptions& o)
      : UsSource("record:" + file, o), file_(std::move(file)) {}

 protected:
  Status open(cv::Size& frame, double& rate) override {
    try {
      reader_ = std::make_unique<io::RecordingReader>(file_);
    } catch (const io::InputError& e) {
      return Status::error("%s", e.what());
    }
    cursor_ = std::make_unique<io::RecordCursor>(*reader_);
    // The size of the first ultrasound frame; then back to the start.
    cv::Mat f;
    std::int64_t t = 0;
    std::uint64_t seq = 0;
    if (const Status s = next(f, t, seq, 0); !s.is_ok()) {
      return Status::error("%s: the recording has no ultrasound frames", what_.c_str());
    }
    frame = f.size();
    rate = reader_->meta().contains("camera") ? reader_->meta().at("camera").value("rate_hz", 25.0) : 25.0;
    cursor_->rewind();
    return Status::ok();
  }
  Status next(cv::Mat& f, std::int64_t& t, std::uint64_t& seq, std::int64_t) override {
    const io::Record* r = cursor_->next(static_cast<std::uint16_t>(io::ScanRecordType::ultrasound));
    if (r == nullptr) return Status::deactivate("%s: end of the recording", what_.c_str());
    io::UltrasoundRecord u = io::decode_ultrasound(r->bytes, file_ + " chunk " + std::to_string(cursor_->chunk()));
    f = std::move(u.image);
    t = u.capture_ns;
    seq = u.sequence;
    return Status::ok();
  }

 private:
  std::string file_;
  std::unique_ptr<io::RecordingReader> reader_;
  std::unique_ptr<io::RecordCursor> cursor_;
};

}  // namespace

cv::Rect parse_crop(const std::string& text) {
  int x = 0, y = 0, w = 0, h = 0;
  char extra = 0;
  if (std::sscanf(text.c_str(), "%d,%d,%dx%d%c", &x, &y, &w, &h, &extra) != 4 || x < 0 || y < 0 || w <= 0 || h <= 0) {
    throw io::InputError("crop '" + text + "': expected X,Y,WxH in pixels (e.g. 120,60,400x480)");
  }
  return {x, y, w, h};
}

std::unique_ptr<UltrasoundSource> open_ultrasound_source(const std::string& spec, const UltrasoundSourceOptions& o) {
  const auto colon = spec.find(':');
  const std::string usage = " (expected v4l2:DEV, video:FILE or record:FILE)";
  if (colon == std::string::npos || colon == 0 || colon + 1 == spec.size()) {
    throw io::InputError("ultrasound source '" + spec + "'" + usage);
  }
  const std::string kind = spec.substr(0, colon), rest = spec.substr(colon + 1);
  if (kind == "v4l2") return std::make_unique<UsV4l2Source>(rest, o);
  if (kind == "video") return std::make_unique<UsVideoSource>(rest, o);
  if (kind == "record") return std::make_unique<UsRecordingSource>(rest, o);
  throw io::InputError("ultrasound source '" + spec + "': unknown kind '" + kind + "'" + usage);
}

}  // namespace ts::hal::sources
