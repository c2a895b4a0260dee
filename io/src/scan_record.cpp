#include "ts/io/scan_record.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <opencv2/imgcodecs.hpp>

#include "ts/io/errors.hpp"

namespace ts::io {
namespace {

class Out {
 public:
  template <typename T>
  void put(T v) {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));  // little-endian hosts only (x86-64, aarch64): checked below
    bytes.insert(bytes.end(), b, b + sizeof(T));
  }
  void pose(const Pose& p) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) put<double>(p.linear()(r, c));
      put<double>(p.translation()(r));
    }
  }
  void blob(std::span<const std::uint8_t> b) {
    put<std::uint32_t>(static_cast<std::uint32_t>(b.size()));
    bytes.insert(bytes.end(), b.begin(), b.end());
  }
  void text(const std::string& s) { blob({reinterpret_cast<const std::uint8_t*>(s.data()), s.size()}); }
  void png(const cv::Mat& m, int type, const char* what) {
    if (m.empty() || m.type() != type) {
      throw std::invalid_argument(std::string("scan record: the ") + what + " image is empty or of the wrong type");
    }
    thread_local std::vector<std::uint8_t> b;  // reused: a fresh 0.7 MB buffer per image costs page faults
    // OpenCV's defaults (zlib level 1, run-length strategy, the fixed SUB filter): 0.68 MB and about
    // 13 ms per rendered 720x576 BGR frame here. Passing the level explicitly makes libpng try every
    // filter per row: 5 % smaller and 80 % slower (perf/bench_recording measures the pair).
    cv::imencode(".png", m, b);
    blob(b);
  }
  std::vector<std::uint8_t> bytes;
};
static_assert(std::endian::native == std::endian::little, "the recording codec writes the host's little-endian bytes");

class In {
 public:
  In(std::span<const std::uint8_t> b, const std::string& where, const char* type) : b_(b), where_(where), type_(type) {}
  template <typename T>
  T get(const char* field) {
    need(sizeof(T), field);
    T v;
    std::memcpy(&v, b_.data() + p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }
  Pose pose(const char* field) {
    need(12 * sizeof(double), field);
    Pose p = Pose::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) p.linear()(r, c) = get<double>(field);
      p.translation()(r) = get<double>(field);
    }
    return p;
  }
  std::span<const std::uint8_t> blob(const char* field) {
    const auto n = get<std::uint32_t>(field);
    need(n, field);
    const auto s = b_.subspan(p_, n);
    p_ += n;
    return s;
  }
  std::string text(const char* field) {
    const auto s = blob(field);
    return {reinterpret_cast<const char*>(s.data()), s.size()};
  }
  cv::Mat png(const char* field, int flags, int type) {
    const auto s = blob(field);
    cv::Mat m;
    try {
      m = cv::imdecode(cv::Mat(1, static_cast<int>(s.size()), CV_8UC1, const_cast<std::uint8_t*>(s.data())), flags);
    } catch (const cv::Exception&) {
      m.release();
    }
    if (m.empty() || m.type() != type) fail(std::string(field) + " does not decode as an image of the right type");
    return m;
  }
  void done() {
    if (p_ != b_.size()) fail(std::to_string(b_.size() - p_) + " bytes after its last field");
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw InputError(where_ + ": " + type_ + " record: " + why + " (a corrupt recording)");
  }

 private:
  void need(std::size_t n, const char* field) const {
    if (b_.size() - p_ < n) fail(std::string("cut off in ") + field);
  }
  std::span<const std::uint8_t> b_;
  std::size_t p_ = 0;
  const std::string& where_;
  const char* type_;
};

}  // namespace

const char* to_string(ScanRecordType t) noexcept {
  switch (t) {
    case ScanRecordType::stereo:
      return "stereo";
    case ScanRecordType::ultrasound:
      return "ultrasound";
    case ScanRecordType::arm:
      return "arm";
    case ScanRecordType::tissue_init:
      return "tissue_init";
    case ScanRecordType::tissue_estimate:
      return "tissue_estimate";
    case ScanRecordType::marker_predict:
      return "marker_predict";
    case ScanRecordType::marker_estimate:
      return "marker_estimate";
    case ScanRecordType::event:
      return "event";
  }
  return "unknown";
}

nlohmann::json camera_meta(const RecordedCamera& c) {
  return {{"width_px", c.width_px},
          {"height_px", c.height_px},
          {"rate_hz", c.rate_hz},
          {"f_px", c.camera.f_px},
          {"cx", c.camera.cx},
          {"cy", c.camera.cy},
          {"baseline_m", c.camera.baseline_m},
          {"doffs", c.camera.doffs}};
}

RecordedCamera recorded_camera(const nlohmann::json& meta, const std::string& path) {
  const std::string where = "recording '" + path + "'";
  if (!meta.contains("camera") || !meta.at("camera").is_object()) {
    throw InputError(where + ": the metadata has no camera object (not a scan recording?)");
  }
  const nlohmann::json& c = meta.at("camera");
  auto number = [&](const char* key) {
    if (!c.contains(key) || !c.at(key).is_number()) {
      throw InputError(where + ": the metadata has no number camera." + key +
                       " (not a scan recording, or from another version)");
    }
    return c.at(key).get<double>();
  };
  RecordedCamera r;
  r.width_px = static_cast<int>(number("width_px"));
  r.height_px = static_cast<int>(number("height_px"));
  r.rate_hz = number("rate_hz");
  r.camera.f_px = static_cast<float>(number("f_px"));
  r.camera.cx = static_cast<float>(number("cx"));
  r.camera.cy = static_cast<float>(number("cy"));
  r.camera.baseline_m = static_cast<float>(number("baseline_m"));
  r.camera.doffs = static_cast<float>(number("doffs"));
  if (r.width_px < 16 || r.height_px < 16 || r.width_px > 8192 || r.height_px > 8192 || !(r.camera.f_px > 0.0f) ||
      !(r.rate_hz > 0.0)) {
    throw InputError(where + ": camera " + std::to_string(r.width_px) + "x" + std::to_string(r.height_px) + " with f " +
                     std::to_string(r.camera.f_px) + " px at " + std::to_string(r.rate_hz) +
                     " Hz is not a camera this pipeline can run");
  }
  return r;
}

std::vector<std::uint8_t> encode(const StereoRecord& r) {
  Out o;
  o.bytes.reserve(r.left.total() * r.left.elemSize() * 2 + 64);  // PNG of noisy frames: about 55 %
  o.put<std::uint64_t>(r.sequence);
  o.put<std::int64_t>(r.capture_ns);
  o.put<std::uint8_t>(r.rectified ? 1 : 0);
  o.png(r.left, CV_8UC3, "left");
  o.png(r.right, CV_8UC3, "right");
  return std::move(o.bytes);
}

std::vector<std::uint8_t> encode(const UltrasoundRecord& r) {
  Out o;
  o.put<std::uint64_t>(r.sequence);
  o.put<std::int64_t>(r.capture_ns);
  o.put<std::uint8_t>(r.in_contact ? 1 : 0);
  o.png(r.image, CV_8UC1, "ultrasound");
  return std::move(o.bytes);
}

std::vector<std::uint8_t> encode(const ArmRecord& r) {
  Out o;
  o.put<std::uint8_t>(r.state);
  o.put<std::uint8_t>(r.status_code);
  o.put<std::uint8_t>(r.fresh);
  for (double q : r.measured_jp) o.put<double>(q);
  o.pose(r.measured_cp);
  o.pose(r.goal);
  for (float e : r.effort) o.put<float>(e);
  return std::move(o.bytes);
}

std::vector<std::uint8_t> encode(const TissueRecord& r) {
  Out o;
  o.put<std::uint64_t>(r.sequence);
  o.put<std::uint8_t>(r.state);
  o.put<std::uint8_t>(r.has_pose ? 1 : 0);
  o.pose(r.T_now_init);
  o.put<std::int32_t>(r.active);
  o.put<std::int32_t>(r.stopped);
  o.put<std::int32_t>(r.reinitialised);
  o.put<std::int32_t>(r.inliers);
  o.put<double>(r.rms_m);
  o.text(r.reason);
  return std::move(o.bytes);
}

std::vector<std::uint8_t> encode(const MarkerRecord& r) {
  Out o;
  o.put<std::uint64_t>(r.sequence);
  o.put<std::int64_t>(r.capture_ns);
  o.put<std::uint8_t>(r.found ? 1 : 0);
  o.pose(r.C_T_M);
  o.put<double>(r.rms_px);
  o.put<std::int32_t>(r.circles_used);
  o.text(r.reason);
  return std::move(o.bytes);
}

std::vector<std::uint8_t> encode_pose(const Pose& p) {
  Out o;
  o.pose(p);
  return std::move(o.bytes);
}

std::vector<std::uint8_t> encode_text(const std::string& s) {
  Out o;
  o.text(s);
  return std::move(o.bytes);
}

StereoRecord decode_stereo(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "stereo");
  StereoRecord r;
  r.sequence = in.get<std::uint64_t>("sequence");
  r.capture_ns = in.get<std::int64_t>("capture_ns");
  r.rectified = in.get<std::uint8_t>("rectified") != 0;
  r.left = in.png("the left image", cv::IMREAD_COLOR, CV_8UC3);
  r.right = in.png("the right image", cv::IMREAD_COLOR, CV_8UC3);
  in.done();
  if (r.left.size() != r.right.size()) in.fail("the left and right images differ in size");
  return r;
}

UltrasoundRecord decode_ultrasound(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "ultrasound");
  UltrasoundRecord r;
  r.sequence = in.get<std::uint64_t>("sequence");
  r.capture_ns = in.get<std::int64_t>("capture_ns");
  r.in_contact = in.get<std::uint8_t>("in_contact") != 0;
  r.image = in.png("the image", cv::IMREAD_GRAYSCALE, CV_8UC1);
  in.done();
  return r;
}

ArmRecord decode_arm(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "arm");
  ArmRecord r;
  r.state = in.get<std::uint8_t>("state");
  r.status_code = in.get<std::uint8_t>("status");
  r.fresh = in.get<std::uint8_t>("fresh");
  for (double& q : r.measured_jp) q = in.get<double>("measured_jp");
  r.measured_cp = in.pose("measured_cp");
  r.goal = in.pose("goal");
  for (float& e : r.effort) e = in.get<float>("effort");
  in.done();
  return r;
}

TissueRecord decode_tissue(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "tissue");
  TissueRecord r;
  r.sequence = in.get<std::uint64_t>("sequence");
  r.state = in.get<std::uint8_t>("state");
  r.has_pose = in.get<std::uint8_t>("has_pose") != 0;
  r.T_now_init = in.pose("T_now_init");
  r.active = in.get<std::int32_t>("active");
  r.stopped = in.get<std::int32_t>("stopped");
  r.reinitialised = in.get<std::int32_t>("reinitialised");
  r.inliers = in.get<std::int32_t>("inliers");
  r.rms_m = in.get<double>("rms_m");
  r.reason = in.text("reason");
  in.done();
  return r;
}

MarkerRecord decode_marker(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "marker");
  MarkerRecord r;
  r.sequence = in.get<std::uint64_t>("sequence");
  r.capture_ns = in.get<std::int64_t>("capture_ns");
  r.found = in.get<std::uint8_t>("found") != 0;
  r.C_T_M = in.pose("C_T_M");
  r.rms_px = in.get<double>("rms_px");
  r.circles_used = in.get<std::int32_t>("circles_used");
  r.reason = in.text("reason");
  in.done();
  return r;
}

Pose decode_pose(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "pose");
  Pose p = in.pose("pose");
  in.done();
  return p;
}

std::string decode_text(std::span<const std::uint8_t> b, const std::string& where) {
  In in(b, where, "event");
  std::string s = in.text("text");
  in.done();
  return s;
}

// ---------------------------------------------------------------------------------------------

ScanRecorder::ScanRecorder(const std::string& path, const nlohmann::json& meta, std::size_t max_pending_images,
                           RecordingOptions options)
    : path_(path), writer_(path, meta, options), max_images_(std::max<std::size_t>(1, max_pending_images)) {
  worker_ = std::thread([this] { run(); });
}

ScanRecorder::~ScanRecorder() { (void)close(); }

bool ScanRecorder::push(ScanRecordType type, std::int64_t t_ns, Body body, int images) {
  std::unique_lock lock(m_);
  if (!error_.empty() || closing_) return false;
  if (pending_images_ + static_cast<std::size_t>(images) > max_images_ && images > 0) {
    ++waits_;
    cv_space_.wait(
        lock, [&] { return pending_images_ + static_cast<std::size_t>(images) <= max_images_ || !error_.empty(); });
    if (!error_.empty()) return false;
  }
  pending_images_ += static_cast<std::size_t>(images);
  queue_.push_back({type, t_ns, std::move(body)});
  cv_work_.notify_one();
  return true;
}

void ScanRecorder::run() {
  for (;;) {
    Item item;
    {
      std::unique_lock lock(m_);
      cv_work_.wait(lock, [&] { return !queue_.empty() || closing_; });
      if (queue_.empty()) return;
      item = std::move(queue_.front());
      queue_.pop_front();
    }
    int images = 0;
    std::string failure;
    try {
      std::vector<std::uint8_t> bytes;
      if (auto* s = std::get_if<StereoRecord>(&item.body)) {
        bytes = encode(*s);
        images = 2;
      } else if (auto* u = std::get_if<UltrasoundRecord>(&item.body)) {
        bytes = encode(*u);
        images = 1;
      } else {
        bytes = std::move(std::get<std::vector<std::uint8_t>>(item.body));
      }
      if (!writer_.add(static_cast<std::uint16_t>(item.type), item.t_ns, bytes)) failure = writer_.error();
    } catch (const std::exception& e) {
      failure = "recording '" + path_ + "': cannot encode a " + to_string(item.type) + " record: " + e.what();
    }
    std::lock_guard lock(m_);
    records_ = writer_.records();
    bytes_ = writer_.bytes_written();
    pending_images_ -= static_cast<std::size_t>(images);
    if (!failure.empty() && error_.empty()) {
      error_ = failure;
      queue_.clear();
      pending_images_ = 0;
    }
    cv_space_.notify_all();
  }
}

bool ScanRecorder::stereo(std::int64_t t_ns, const StereoRecord& r) {
  StereoRecord c{r.sequence, r.capture_ns, r.rectified, r.left.clone(), r.right.clone()};
  return push(ScanRecordType::stereo, t_ns, std::move(c), 2);
}
bool ScanRecorder::ultrasound(std::int64_t t_ns, const UltrasoundRecord& r) {
  UltrasoundRecord c{r.sequence, r.capture_ns, r.in_contact, r.image.clone()};
  return push(ScanRecordType::ultrasound, t_ns, std::move(c), 1);
}
bool ScanRecorder::arm(std::int64_t t_ns, const ArmRecord& r) { return push(ScanRecordType::arm, t_ns, encode(r), 0); }
bool ScanRecorder::tissue(std::int64_t t_ns, ScanRecordType type, const TissueRecord& r) {
  return push(type, t_ns, encode(r), 0);
}
bool ScanRecorder::marker_predict(std::int64_t t_ns, const Pose& C_T_M) {
  return push(ScanRecordType::marker_predict, t_ns, encode_pose(C_T_M), 0);
}
bool ScanRecorder::marker(std::int64_t t_ns, const MarkerRecord& r) {
  return push(ScanRecordType::marker_estimate, t_ns, encode(r), 0);
}
bool ScanRecorder::event(std::int64_t t_ns, const std::string& text) {
  return push(ScanRecordType::event, t_ns, encode_text(text), 0);
}

bool ScanRecorder::close() {
  {
    std::lock_guard lock(m_);
    if (closed_) return error_.empty();
    closing_ = true;
  }
  cv_work_.notify_all();
  if (worker_.joinable()) worker_.join();
  const bool ok = writer_.close();
  std::lock_guard lock(m_);
  closed_ = true;
  records_ = writer_.records();
  bytes_ = writer_.bytes_written();
  if (!ok && error_.empty()) error_ = writer_.error();
  return error_.empty();
}

bool ScanRecorder::ok() const {
  std::lock_guard lock(m_);
  return error_.empty();
}
std::string ScanRecorder::error() const {
  std::lock_guard lock(m_);
  return error_;
}
std::uint64_t ScanRecorder::records() const {
  std::lock_guard lock(m_);
  return records_;
}
std::uint64_t ScanRecorder::bytes_written() const {
  std::lock_guard lock(m_);
  return bytes_;
}
std::uint64_t ScanRecorder::waits() const {
  std::lock_guard lock(m_);
  return waits_;
}

}  // namespace ts::io
