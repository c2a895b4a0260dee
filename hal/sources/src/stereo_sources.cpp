#include "ts/hal/sources/stereo_sources.hpp"

#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <thread>
#include <vector>

#include "capture_thread.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/recording.hpp"
#include "ts/io/scan_record.hpp"

namespace ts::hal::sources {
namespace {

/// A printf-style pattern with one integer conversion (%d, %4d, %04d; %% is a percent sign).
struct IndexPattern {
  std::string head, tail;
  int width = 0;
  bool zero = false;
};

/// The pattern parsed; false when it has no integer conversion, more than one, or another one.
bool parse_index_pattern(const std::string& p, IndexPattern& out) {
  int n = 0;
  std::string* part = &out.head;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p[i] != '%') {
      *part += p[i];
      continue;
    }
    if (i + 1 < p.size() && p[i + 1] == '%') {
      *part += '%';
      ++i;
      continue;
    }
    std::size_t j = i + 1;
    if (j < p.size() && p[j] == '0') {
      out.zero = true;
      ++j;
    }
    while (j < p.size() && std::isdigit(static_cast<unsigned char>(p[j])) != 0) {
      out.width = out.width * 10 + (p[j] - '0');
      if (out.width > 32) return false;
      ++j;
    }
    if (j >= p.size() || p[j] != 'd' || ++n > 1) return false;
    part = &out.tail;
    i = j;
  }
  return n == 1;
}

std::string format_index(const IndexPattern& p, int k) {
  std::string digits = std::to_string(k);
  if (static_cast<int>(digits.size()) < p.width) {
    digits.insert(0, static_cast<std::size_t>(p.width) - digits.size(), p.zero ? '0' : ' ');
  }
  return p.head + digits + p.tail;
}

/// The common part: lifecycle, geometry checks, copying into the caller's buffers.
class CvSource : public SourceLifecycle<StereoSource> {
 public:
  explicit CvSource(std::string what) : what_(std::move(what)) {}

  Status configure() override {
    if (const Status s = lifecycle_.can_configure(); !s) return s;
    Status s = Status::ok();
    try {
      s = open();
    } catch (const std::exception& e) {
      s = Status::error("%s: %s", what_.c_str(), e.what());
    }
    if (!s.is_ok()) return s;
    info_.source = what_;
    lifecycle_.commit(LifecycleState::inactive);
    return Status::ok();
  }
  [[nodiscard]] CameraInfo info() const override { return info_; }
  [[nodiscard]] std::uint64_t dropped() const noexcept override { return 0; }

  Status grab(StereoFrame& out, std::int64_t timeout_ns) noexcept override {
    if (const Status s = lifecycle_.can_read(); !s) return s;
    if (lifecycle_.state() != LifecycleState::active) return Status::error("%s: grab() needs it active", what_.c_str());
    if (out.left.width() != info_.width_px || out.left.height() != info_.height_px || out.left.channels() != 3 ||
        out.right.width() != info_.width_px || out.right.height() != info_.height_px || out.right.channels() != 3) {
      return Status::error("%s: frame buffers must be %dx%d BGR", what_.c_str(), info_.width_px, info_.height_px);
    }
    try {
      cv::Mat l, r;
      std::int64_t t = 0;
      std::uint64_t seq = 0;
      if (const Status s = next(l, r, t, seq, timeout_ns); !s.is_ok()) return s;
      if (l.type() != CV_8UC3 || r.type() != CV_8UC3 || l.cols != info_.width_px || l.rows != info_.height_px ||
          r.size() != l.size()) {
        return Status::error("%s: pair %llu is %dx%d / %dx%d (type %d), the source started at %dx%d BGR", what_.c_str(),
                             static_cast<unsigned long long>(seq), l.cols, l.rows, r.cols, r.rows, l.type(),
                             info_.width_px, info_.height_px);
      }
      l.copyTo(io::mat_of(out.left));  // the caller's buffers (checked above): written in place
      r.copyTo(io::mat_of(out.right));
      out.capture_ns = t;
      out.sequence = seq;
      out.rectified = info_.rectified;
      return Status::ok();
    } catch (const std::exception& e) {
      return Status::error("%s: %s", what_.c_str(), e.what());
    }
  }

 protected:
  virtual Status open() = 0;
  virtual Status next(cv::Mat& l, cv::Mat& r, std::int64_t& capture_ns, std::uint64_t& seq,
                      std::int64_t timeout_ns) = 0;
  /// Splits a side-by-side frame (an even width) into its halves.
  static void split(const cv::Mat& f, cv::Mat& l, cv::Mat& r) {
    const int w = f.cols / 2;
    l = f(cv::Rect(0, 0, w, f.rows)).clone();
    r = f(cv::Rect(w, 0, w, f.rows)).clone();
  }

  std::string what_;
  CameraInfo info_;
};

// ---------------------------------------------------------------------------------------------

class ImageSequenceSource final : public CvSource {
 public:
  ImageSequenceSource(std::string left, std::string right, const StereoSourceOptions& o)
      : CvSource("images:" + left + "," + right), left_(std::move(left)), right_(std::move(right)), o_(o) {}

 protected:
  Status open() override {
    for (const auto& [text, pattern] : {std::pair{&left_, &lp_}, std::pair{&right_, &rp_}}) {
      if (!parse_index_pattern(*text, *pattern)) {
        return Status::error("%s: '%s' needs exactly one integer conversion, e.g. left_%%04d.png", what_.c_str(),
                             text->c_str());
      }
    }
    if (!(o_.rate_hz > 0.0)) return Status::error("%s: the rate must be positive", what_.c_str());
    first_ = std::filesystem::exists(format_index(lp_, 0)) ? 0 : 1;
    const std::string l0 = format_index(lp_, first_), r0 = format_index(rp_, first_);
    const cv::Mat l = cv::imread(l0, cv::IMREAD_COLOR), r = cv::imread(r0, cv::IMREAD_COLOR);
    if (l.empty())
      return Status::error("%s: no first left image ('%s' is missing or not an image)", what_.c_str(), l0.c_str());
    if (r.empty())
      return Status::error("%s: no first right image ('%s' is missing or not an image)", what_.c_str(), r0.c_str());
    if (l.size() != r.size()) {
      return Status::error("%s: '%s' is %dx%d, '%s' %dx%d", what_.c_str(), l0.c_str(), l.cols, l.rows, r0.c_str(),
                           r.cols, r.rows);
    }
    info_ = {l.cols, l.rows, o_.rate_hz, o_.rectified, {}};
    k_ = first_;
    return Status::ok();
  }
  Status next(cv::Mat& l, cv::Mat& r, std::int64_t& t, std::uint64_t& seq, std::int64_t) override {
    const std::string lp = format_index(lp_, k_), rp = format_index(rp_, k_);
    if (!std::filesystem::exists(lp)) return Status::deactivate("%s: end of the sequence at %d", what_.c_str(), k_);
    l = cv::imread(lp, cv::IMREAD_COLOR);
    r = cv::imread(rp, cv::IMREAD_COLOR);
    if (l.empty() || r.empty()) {
      return Status::error("%s: cannot read '%s'", what_.c_str(), (l.empty() ? lp : rp).c_str());
    }
    seq = static_cast<std::uint64_t>(k_ - first_);
    t = static_cast<std::int64_t>(std::llround(static_cast<double>(seq) * 1e9 / o_.rate_hz));
    ++k_;
    return Status::ok();
  }

 private:
  std::string left_, right_;
  IndexPattern lp_, rp_;
  StereoSourceOptions o_;
  int first_ = 0, k_ = 0;
};

// ---------------------------------------------------------------------------------------------

class VideoSource final : public CvSource {
 public:
  VideoSource(std::string first, std::string second, const StereoSourceOptions& o)
      : CvSource("video:" + first + (second.empty() ? "" : "," + second)),
        first_(std::move(first)),
        second_(std::move(second)),
        o_(o) {}

 protected:
  Status open() override {
    for (const std::string& f : {first_, second_}) {
      if (f.empty()) continue;
      if (!std::filesystem::is_regular_file(f)) return Status::error("%s: no file '%s'", what_.c_str(), f.c_str());
    }
    if (!a_.open(first_, cv::CAP_FFMPEG)) {
      return Status::error("%s: '%s' is not a video OpenCV can read (FFmpeg backend)", what_.c_str(), first_.c_str());
    }
    if (!second_.empty() && !b_.open(second_, cv::CAP_FFMPEG)) {
      return Status::error("%s: '%s' is not a video OpenCV can read (FFmpeg backend)", what_.c_str(), second_.c_str());
    }
    const int w = static_cast<int>(a_.get(cv::CAP_PROP_FRAME_WIDTH)),
              h = static_cast<int>(a_.get(cv::CAP_PROP_FRAME_HEIGHT));
    if (second_.empty() && (w % 2 != 0 || w < 2)) {
      return Status::error("%s: a side-by-side video needs an even width, '%s' is %d px wide", what_.c_str(),
                           first_.c_str(), w);
    }
    if (!second_.empty()) {
      const int w2 = static_cast<int>(b_.get(cv::CAP_PROP_FRAME_WIDTH)),
                h2 = static_cast<int>(b_.get(cv::CAP_PROP_FRAME_HEIGHT));
      if (w2 != w || h2 != h) {
        return Status::error("%s: the left video is %dx%d, the right %dx%d", what_.c_str(), w, h, w2, h2);
      }
    }
    const double fps = a_.get(cv::CAP_PROP_FPS);
    info_ = {second_.empty() ? w / 2 : w, h, fps > 0.0 ? fps : o_.rate_hz, o_.rectified, {}};
    return Status::ok();
  }
  Status next(cv::Mat& l, cv::Mat& r, std::int64_t& t, std::uint64_t& seq, std::int64_t) override {
    cv::Mat f;
    if (!a_.read(f) || f.empty())
      return Status::deactivate("%s: end of the video after %llu frames", what_.c_str(),
                                static_cast<unsigned long long>(frames_));
    const double ms = a_.get(cv::CAP_PROP_POS_MSEC);
    if (second_.empty()) {
      split(f, l, r);
    } else {
      l = f;
      if (!b_.read(r) || r.empty()) {
        return Status::deactivate("%s: the right video ended after %llu frames", what_.c_str(),
                                  static_cast<unsigned long long>(frames_));
      }
    }
    seq = frames_++;
    t = ms > 0.0 ? static_cast<std::int64_t>(std::llround(ms * 1e6))
                 : static_cast<std::int64_t>(std::llround(static_cast<double>(seq) * 1e9 / info_.rate_hz));
    return Status::ok();
  }

 private:
  std::string first_, second_;
  StereoSourceOptions o_;
  cv::VideoCapture a_, b_;
  std::uint64_t frames_ = 0;
};

// ---------------------------------------------------------------------------------------------

class V4l2Source final : public CvSource {
 public:
  V4l2Source(std::string first, std::string second, const StereoSourceOptions& o)
      : CvSource("v4l2:" + first + (second.empty() ? "" : "," + second)),
        first_(std::move(first)),
        second_(std::move(second)),
        o_(o),
        capture_(o.queue_pairs, [this](Pair& p) { return read_pair(p.l, p.r); }) {}
  ~V4l2Source() override { stop(); }
  [[nodiscard]] std::uint64_t dropped() const noexcept override { return capture_.queue().dropped(); }

 protected:
  Status open() override {
    for (const std::string& d : {first_, second_}) {
      if (d.empty()) continue;
      if (!std::filesystem::exists(d)) {
        return Status::error("%s: no device '%s' (is the camera plugged in? `v4l2-ctl --list-devices`)", what_.c_str(),
                             d.c_str());
      }
    }
    auto open_one = [&](cv::VideoCapture& c, const std::string& d) {
      if (!c.open(d, cv::CAP_V4L2)) return false;
      if (o_.width_px > 0) c.set(cv::CAP_PROP_FRAME_WIDTH, o_.width_px);
      if (o_.height_px > 0) c.set(cv::CAP_PROP_FRAME_HEIGHT, o_.height_px);
      c.set(cv::CAP_PROP_BUFFERSIZE, 1);
      return true;
    };
    if (!open_one(a_, first_)) {
      return Status::error("%s: '%s' does not open as a V4L2 capture device (permissions: the video group?)",
                           what_.c_str(), first_.c_str());
    }
    if (!second_.empty() && !open_one(b_, second_)) {
      return Status::error("%s: '%s' does not open as a V4L2 capture device", what_.c_str(), second_.c_str());
    }
    cv::Mat l, r;
    if (!read_pair(l, r)) return Status::error("%s: the device gives no frames", what_.c_str());
    const double fps = a_.get(cv::CAP_PROP_FPS);
    info_ = {l.cols, l.rows, fps > 0.0 ? fps : 25.0, o_.rectified, {}};
    return Status::ok();
  }
  Status start() override {
    capture_.start();
    return Status::ok();
  }
  void stop() noexcept override { capture_.stop(); }
  Status next(cv::Mat& l, cv::Mat& r, std::int64_t& t, std::uint64_t& seq, std::int64_t timeout_ns) override {
    Pair p;
    if (!capture_.queue().pop(p, timeout_ns)) {
      if (capture_.queue().closed())
        return Status::deactivate("%s: the device stopped giving frames (unplugged?)", what_.c_str());
      return Status::error("%s: no pair within %.0f ms", what_.c_str(), 1e-6 * static_cast<double>(timeout_ns));
    }
    l = std::move(p.l);
    r = std::move(p.r);
    t = p.t;
    seq = p.seq;
    return Status::ok();
  }

 private:
  struct Pair {
    cv::Mat l, r;
    std::int64_t t = 0;
    std::uint64_t seq = 0;
  };
  bool read_pair(cv::Mat& l, cv::Mat& r) {
    // Grab both first (the closest exposure times two devices allow), then decode.
    if (!a_.grab() || (!second_.empty() && !b_.grab())) return false;
    cv::Mat f;
    if (!a_.retrieve(f) || f.empty()) return false;
    if (second_.empty()) {
      if (f.cols % 2 != 0) return false;
      split(f, l, r);
      return true;
    }
    l = f;
    return b_.retrieve(r) && !r.empty() && r.size() == l.size();
  }
  std::string first_, second_;
  StereoSourceOptions o_;
  cv::VideoCapture a_, b_;
  CaptureThread<Pair> capture_;
};

// ---------------------------------------------------------------------------------------------

class RecordingSource final : public CvSource {
 public:
  explicit RecordingSource(std::string file) : CvSource("record:" + file), file_(std::move(file)) {}
  [[nodiscard]] std::optional<kernels::RectifiedCamera> rectified_camera() const override { return camera_; }

 protected:
  Status open() override {
    try {
      reader_ = std::make_unique<io::RecordingReader>(file_);
    } catch (const io::InputError& e) {
      return Status::error("%s", e.what());
    }
    cursor_ = std::make_unique<io::RecordCursor>(*reader_);
    const io::RecordedCamera c = io::recorded_camera(reader_->meta(), file_);  // InputError: configure's error
    camera_ = c.camera;
    info_ = {c.width_px, c.height_px, c.rate_hz, true, {}};
    return Status::ok();
  }
  Status next(cv::Mat& l, cv::Mat& r, std::int64_t& t, std::uint64_t& seq, std::int64_t) override {
    const io::Record* rec = cursor_->next(static_cast<std::uint16_t>(io::ScanRecordType::stereo));
    if (rec == nullptr) {
      return Status::deactivate("%s: end of the recording%s", what_.c_str(),
                                reader_->recovered() ? " (its last complete chunk)" : "");
    }
    io::StereoRecord s = io::decode_stereo(rec->bytes, file_ + " chunk " + std::to_string(cursor_->chunk()));
    l = std::move(s.left);
    r = std::move(s.right);
    t = s.capture_ns;
    seq = s.sequence;
    return Status::ok();
  }

 private:
  std::string file_;
  std::unique_ptr<io::RecordingReader> reader_;
  std::unique_ptr<io::RecordCursor> cursor_;
  std::optional<kernels::RectifiedCamera> camera_;
};

}  // namespace

StereoSourceSpec parse_stereo_source(const std::string& spec) {
  const auto colon = spec.find(':');
  const std::string usage =
      " (expected v4l2:DEV[,DEV2], video:FILE[,FILE2], images:LEFT_PATTERN,RIGHT_PATTERN or record:FILE)";
  if (colon == std::string::npos || colon == 0) throw io::InputError("stereo source '" + spec + "'" + usage);
  StereoSourceSpec s;
  s.kind = spec.substr(0, colon);
  const std::string rest = spec.substr(colon + 1);
  const auto comma = s.kind == "record" ? std::string::npos : rest.find(',');
  s.first = rest.substr(0, comma);
  if (comma != std::string::npos) s.second = rest.substr(comma + 1);
  if (s.kind != "v4l2" && s.kind != "video" && s.kind != "images" && s.kind != "record") {
    throw io::InputError("stereo source '" + spec + "': unknown kind '" + s.kind + "'" + usage);
  }
  if (s.first.empty() || (comma != std::string::npos && s.second.empty())) {
    throw io::InputError("stereo source '" + spec + "': an empty device or file name" + usage);
  }
  if (s.kind == "images" && s.second.empty()) {
    throw io::InputError("stereo source '" + spec + "': images needs a left and a right pattern" + usage);
  }
  if (s.second.find(',') != std::string::npos) {
    throw io::InputError("stereo source '" + spec + "': at most two devices or files" + usage);
  }
  return s;
}

std::unique_ptr<StereoSource> open_stereo_source(const std::string& spec, const StereoSourceOptions& options) {
  const StereoSourceSpec s = parse_stereo_source(spec);
  if (s.kind == "images") return std::make_unique<ImageSequenceSource>(s.first, s.second, options);
  if (s.kind == "video") return std::make_unique<VideoSource>(s.first, s.second, options);
  if (s.kind == "v4l2") return std::make_unique<V4l2Source>(s.first, s.second, options);
  return std::make_unique<RecordingSource>(s.first);
}

}  // namespace ts::hal::sources
