// The one table of loop rates, priorities, deadlines and timeouts. Every loop, watchdog and
// timeout in the project refers to these names; change a number here and nowhere else.
//
// Sources: the paper (Sec. III-B, IV-A: marker/servo feedback 25 Hz, reconstruction + tissue
// tracking about 10 Hz, 720x576 images) and the dVRK (../shared/research/dvrk_protocol.md:
// IO/PID at 1.5 kHz, board watchdog 30 ms, 20 ms receive timeout at start-up, power-up timing).
#pragma once

#include <array>
#include <cstdint>
#include <string_view>

namespace ts::rates {

/// One fixed-rate group of the control executive.
struct RateGroup {
  std::string_view name;
  double rate_hz;            ///< nominal rate
  std::int64_t period_ns;    ///< 1e9 / rate_hz, rounded to the nanosecond
  int priority;              ///< SCHED_FIFO priority asked for in real-time mode (1..99; 0 = SCHED_OTHER)
  std::int64_t deadline_ns;  ///< a cycle finishing later than this after its release is an overrun
  std::int64_t latency_ns;   ///< virtual-time mode: fixed delay from release to delivery of the result (<= period)
  int nice = 0;              ///< real-time mode, SCHED_OTHER groups (priority 0): the thread's nice value
};

[[nodiscard]] constexpr std::int64_t period_from_hz(double hz) noexcept {
  return static_cast<std::int64_t>(1e9 / hz + 0.5);  // NOLINT(bugprone-incorrect-roundings): hz > 0, constexpr
}

/// Servo loop: read boards, joint/Cartesian control, PID, write boards (the dVRK IO/PID rate).
inline constexpr RateGroup kServo{"servo", 1500.0, period_from_hz(1500.0), 80, period_from_hz(1500.0), 0};
// The vision loops run SCHED_OTHER, below every SCHED_FIFO thread. Vision can saturate the CPUs
// (a slow PC, a sanitizer build, a long reconstruction); were it SCHED_FIFO, the kernel's real-time
// throttling (sched_rt_runtime_us, 950 ms of every 1 s by default) would then stop all SCHED_FIFO
// threads for the rest of each second, the servo with them: 51 ms measured on 2 cores, past the
// boards' 30 ms watchdog. The probe loop is niced above the tissue loop: its cycles are short and
// its goal feeds the servo.
// Delivery latencies (virtual time, where compute takes no time): a vision loop's result reaches
// the other loops this long after its release, the time its work takes on the controller PC.
// Measured here (2-core VM, AVX-512; docs/scan.md): marker detection + PnP + PBVS 0.8-2.2 ms a
// call; ELAS + cloud + tracking 17-18 ms median, 26 ms at most. Rounded up with room for a busier
// PC. In real time the latency is the work itself.
/// Probe loop: KeyDot marker detection + PnP, PBVS control law (paper: 25 Hz).
inline constexpr RateGroup kProbe{"probe", 25.0, period_from_hz(25.0), 0, period_from_hz(25.0), 5'000'000, -5};
/// Tissue loop: ELAS reconstruction + five-part tissue tracking (paper: about 10 Hz).
inline constexpr RateGroup kTissue{"tissue", 10.0, period_from_hz(10.0), 0, period_from_hz(10.0), 30'000'000, 0};

inline constexpr std::array<RateGroup, 3> kAllGroups{kServo, kProbe, kTissue};

// --- Sensors ----------------------------------------------------------------------------------
/// Stereo endoscope frame rate and the image size the pipeline runs at (paper Sec. IV-A).
inline constexpr double kCameraRate_hz = 25.0;
inline constexpr int kImageWidth_px = 720;
inline constexpr int kImageHeight_px = 576;
/// Typical capture-to-delivery latency of the endoscope video; marker poses are matched to the arm
/// pose at the image's capture time, not the newest one.
inline constexpr std::int64_t kCameraLatency_ns = 40'000'000;
/// Ultrasound B-mode frame rate.
inline constexpr double kUltrasoundRate_hz = 25.0;

// --- Boards (FPGA1394/QLA) ----------------------------------------------------------------------
/// Board watchdog period programmed at start-up; any write refreshes it; expiry turns amps off.
inline constexpr std::int64_t kBoardWatchdog_ns = 30'000'000;
/// Receive timeout for discovery and configuration transactions (the dVRK host library's 20 ms).
inline constexpr std::int64_t kBoardInitTimeout_ns = 20'000'000;
/// Receive budget for one real-time read inside a servo cycle; a late reply marks the data stale.
inline constexpr std::int64_t kBoardCycleTimeout_ns = 400'000;
/// Consecutive stale reads the servo loop extrapolates through before it faults.
inline constexpr int kMaxStaleReads = 5;
/// Power-up: IO ignores power faults this long after the request, and fails if the boards are not
/// fully powered after kPowerUpTimeout_ns.
inline constexpr std::int64_t kPowerFaultIgnore_ns = 200'000'000;
inline constexpr std::int64_t kPowerUpTimeout_ns = 3'000'000'000;
/// Firmware hold-off of the amplifiers after motor supply voltage is good.
inline constexpr std::int64_t kAmpHoldoff_ns = 40'000'000;

// --- Vision loss ----------------------------------------------------------------------------------
/// Marker not found for this long: hold the last safe setpoint (resume when found).
inline constexpr std::int64_t kMarkerLostHold_ns = 120'000'000;
/// Tissue track lost or degraded for this long while holding: retract along the probe axis.
inline constexpr std::int64_t kTissueLostRetract_ns = 1'000'000'000;

// --- Motion platform (CANopen) -----------------------------------------------------------------
inline constexpr double kStageRate_hz = 100.0;
inline constexpr std::int64_t kStageHeartbeatTimeout_ns = 300'000'000;
inline constexpr std::int64_t kSdoTimeout_ns = 100'000'000;

}  // namespace ts::rates
