// The records of a scan's recording (the container is recording.hpp): what the controller saw,
// what it estimated and what it commanded, so that `tissue-scan replay` can run the vision
// pipeline again and a recorded session can be scanned again offline.
//
// Record bodies (little endian; poses as their 3x4 [R | t] in row-major doubles, metres, so that a
// pose read back is bit-identical to the one written):
//   stereo           u64 sequence, i64 capture_ns, u8 rectified, u32 n, left PNG (n bytes), u32 m,
//                    right PNG (lossless BGR)
//   ultrasound       u64 sequence, i64 capture_ns, u8 in_contact, u32 n, PNG (grey)
//   arm              u8 state, u8 status code, u8 fresh board bits, 6 f64 measured_jp, 12 f64
//                    measured_cp (B_T_E), 12 f64 goal (servo_cp), 7 f32 efforts (Nm | N)
//   tissue_init,     u64 pair sequence, u8 state, u8 has pose, 12 f64 T_now_init, i32 active,
//   tissue_estimate  stopped, reinitialised, inliers, f64 rms_m, u32 n, reason (n bytes)
//   marker_predict   12 f64 C_T_M (the prior the tracker was given before the next update)
//   marker_estimate  u64 pair sequence, i64 capture_ns, u8 found, 12 f64 C_T_M, f64 rms_px,
//                    i32 circles used, u32 n, reason
//   event            u32 n, text (phase changes, faults, the stop reason)
// A record's t_ns is the run's clock when it happened (a pair's: when it was delivered).
#pragma once

#include <array>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <opencv2/core.hpp>
#include <span>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "ts/core/pose.hpp"
#include "ts/io/recording.hpp"
#include "ts/kernels/geometry/cloud.hpp"

namespace ts::io {

enum class ScanRecordType : std::uint16_t {
  stereo = 1,
  ultrasound = 2,
  arm = 3,
  tissue_init = 4,
  tissue_estimate = 5,
  marker_predict = 6,
  marker_estimate = 7,
  event = 8,
};
[[nodiscard]] const char* to_string(ScanRecordType t) noexcept;

struct StereoRecord {
  std::uint64_t sequence = 0;
  std::int64_t capture_ns = 0;
  bool rectified = true;
  cv::Mat left, right;  ///< CV_8UC3
};
struct UltrasoundRecord {
  std::uint64_t sequence = 0;
  std::int64_t capture_ns = 0;
  bool in_contact = false;
  cv::Mat image;  ///< CV_8UC1
};
struct ArmRecord {
  std::uint8_t state = 0;        ///< control::ArmState
  std::uint8_t status_code = 0;  ///< StatusCode of the cycle
  std::uint8_t fresh = 0;
  std::array<double, 6> measured_jp{};
  Pose measured_cp = Pose::Identity();
  Pose goal = Pose::Identity();
  std::array<float, 7> effort{};
};
struct TissueRecord {
  std::uint64_t sequence = 0;  ///< of the stereo pair it was computed on
  std::uint8_t state = 0;      ///< control::TrackState
  bool has_pose = false;
  Pose T_now_init = Pose::Identity();
  std::int32_t active = 0, stopped = 0, reinitialised = 0, inliers = 0;
  double rms_m = 0.0;
  std::string reason;
};
struct MarkerRecord {
  std::uint64_t sequence = 0;
  std::int64_t capture_ns = 0;
  bool found = false;
  Pose C_T_M = Pose::Identity();
  double rms_px = 0.0;
  std::int32_t circles_used = 0;
  std::string reason;
};

/// The rectified camera of a scan's recording, in its metadata's "camera" object (width_px,
/// height_px, rate_hz, f_px, cx, cy, baseline_m, doffs; the writer may add more fields).
struct RecordedCamera {
  int width_px = 0, height_px = 0;
  double rate_hz = 0.0;
  kernels::RectifiedCamera camera;
};
[[nodiscard]] nlohmann::json camera_meta(const RecordedCamera& c);
/// Reads meta["camera"]. Throws InputError naming `path` and the field when it is missing or not a
/// number, or when it is no camera the pipeline can run (16 to 8192 px, f and rate positive).
[[nodiscard]] RecordedCamera recorded_camera(const nlohmann::json& meta, const std::string& path);

/// Encoders (the body of one record). Stereo and ultrasound encode their images as PNG.
[[nodiscard]] std::vector<std::uint8_t> encode(const StereoRecord& r);
[[nodiscard]] std::vector<std::uint8_t> encode(const UltrasoundRecord& r);
[[nodiscard]] std::vector<std::uint8_t> encode(const ArmRecord& r);
[[nodiscard]] std::vector<std::uint8_t> encode(const TissueRecord& r);
[[nodiscard]] std::vector<std::uint8_t> encode(const MarkerRecord& r);
[[nodiscard]] std::vector<std::uint8_t> encode_pose(const Pose& p);
[[nodiscard]] std::vector<std::uint8_t> encode_text(const std::string& s);

/// Decoders: throw InputError naming `where` (file, chunk, record) and the field when the body
/// is short, too long, or an image does not decode.
[[nodiscard]] StereoRecord decode_stereo(std::span<const std::uint8_t> b, const std::string& where);
[[nodiscard]] UltrasoundRecord decode_ultrasound(std::span<const std::uint8_t> b, const std::string& where);
[[nodiscard]] ArmRecord decode_arm(std::span<const std::uint8_t> b, const std::string& where);
[[nodiscard]] TissueRecord decode_tissue(std::span<const std::uint8_t> b, const std::string& where);
[[nodiscard]] MarkerRecord decode_marker(std::span<const std::uint8_t> b, const std::string& where);
[[nodiscard]] Pose decode_pose(std::span<const std::uint8_t> b, const std::string& where);
[[nodiscard]] std::string decode_text(std::span<const std::uint8_t> b, const std::string& where);

/// Records a scan: the producer (the scan's loop) hands records over in order; a worker thread
/// encodes them (the PNGs are the expensive part, about 25 ms per 720x576 image) and appends them
/// to a RecordingWriter in the same order. At most `max_pending_images` images wait; beyond that
/// the producer waits for the worker (counted in waits()): the recording is complete rather than
/// the run fast. Not for the servo thread of a real-time deployment (it may wait); the scan's
/// loops run in one thread in virtual time.
class ScanRecorder {
 public:
  /// Throws InputError as RecordingWriter does.
  ScanRecorder(const std::string& path, const nlohmann::json& meta, std::size_t max_pending_images = 16,
               RecordingOptions options = {});
  ~ScanRecorder();  ///< close()
  ScanRecorder(const ScanRecorder&) = delete;
  ScanRecorder& operator=(const ScanRecorder&) = delete;

  /// Each returns false once recording has failed (error()); the images are copied.
  bool stereo(std::int64_t t_ns, const StereoRecord& r);
  bool ultrasound(std::int64_t t_ns, const UltrasoundRecord& r);
  bool arm(std::int64_t t_ns, const ArmRecord& r);
  bool tissue(std::int64_t t_ns, ScanRecordType type, const TissueRecord& r);
  bool marker_predict(std::int64_t t_ns, const Pose& C_T_M);
  bool marker(std::int64_t t_ns, const MarkerRecord& r);
  bool event(std::int64_t t_ns, const std::string& text);

  /// Waits for the worker, writes the index and closes; true when everything was written.
  bool close();
  [[nodiscard]] bool ok() const;
  [[nodiscard]] std::string error() const;
  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  [[nodiscard]] std::uint64_t records() const;
  [[nodiscard]] std::uint64_t bytes_written() const;
  [[nodiscard]] std::uint64_t waits() const;

 private:
  using Body = std::variant<std::vector<std::uint8_t>, StereoRecord, UltrasoundRecord>;
  // NOLINTNEXTLINE(bugprone-exception-escape): moving the cv::Mat of a record does not throw
  struct Item {
    ScanRecordType type{};
    std::int64_t t_ns = 0;
    Body body;
  };
  bool push(ScanRecordType type, std::int64_t t_ns, Body body, int images);
  void run();

  std::string path_;
  RecordingWriter writer_;
  std::size_t max_images_;
  mutable std::mutex m_;
  std::condition_variable cv_work_, cv_space_;
  std::deque<Item> queue_;
  std::size_t pending_images_ = 0;
  std::uint64_t waits_ = 0, records_ = 0, bytes_ = 0;
  bool closing_ = false, closed_ = false;
  std::string error_;
  std::thread worker_;
};

}  // namespace ts::io
