// The 3-axis motion platform as a CANopen master over one CAN bus: hal::MotionStage for three
// CiA 402 drives (one per axis x, y, z), real ones on can0 or the bench's simulated drives.
//
// configure()  NMT reset communication and wait for every node's boot-up; per node: device type
//              (0x1000 must be CiA 402), device name (0x1008, segmented), mode of operation
//              (cyclic synchronous position, falling back to profile position when the drive
//              refuses it), interpolation period, following-error window, heartbeat producer
//              time, RPDO1 = controlword + target position and TPDO1 = statusword + position
//              actual, both synchronous (every SYNC); the other PDOs disabled.
// activate()   per node by expedited SDO: fault reset if needed, target := actual, then the
//              controlword sequence 0x06, 0x07, 0x0F with the statusword checked after each step;
//              the actual positions become home; NMT start (operational).
// command_position()  one cycle: RPDO1 to every node (controlword in bytes 0-1, the CiA 402
//              default place), then SYNC; waits at most `reply_budget_ns` for the TPDO1 of each
//              node. CSP drives actuate the target at the next SYNC, so the position read after
//              cycle k is the target of cycle k-1.
// Faults stop every axis (quick stop in RPDO1 + SYNC) and turn the call's Status into deactivate
// with the reason: an EMCY or a statusword fault bit, a following error, a heartbeat older than the
// consumer timeout, a node leaving the operational state, TPDO1 missing for `max_missed_tpdos`
// cycles in a row, or a failed bus.
// deactivate() shutdown (0x06, amplifiers off) by SDO to every node, then NMT pre-operational;
// finalize() also NMT stop.
//
// Units: positions in metres from home (MotionStage), counts on the wire; `counts_per_mm` is the
// drives' position scale. Clock: heartbeat ages and sample times; bus timeouts are real time.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>

#include "ts/core/rates.hpp"
#include "ts/hal/clock.hpp"
#include "ts/hal/motion_stage.hpp"
#include "ts/io/can.hpp"
#include "ts/io/canopen.hpp"

namespace ts::hal::canopen {

struct StageConfig {
  std::array<int, 3> nodes{1, 2, 3};  ///< node ids of the x, y and z drives
  double rate_hz = rates::kStageRate_hz;
  double counts_per_mm = 1000.0;
  double following_error_window_mm = 2.0;
  std::uint16_t heartbeat_producer_ms = 100;
  std::int64_t heartbeat_timeout_ns = rates::kStageHeartbeatTimeout_ns;
  std::int64_t boot_timeout_ns = 1'000'000'000;
  std::int64_t sdo_timeout_ns = rates::kSdoTimeout_ns;
  std::int64_t state_change_timeout_ns = 500'000'000;  ///< per CiA 402 step in activate()
  int max_missed_tpdos = 10;
  double pp_velocity_mm_s = 20.0;  ///< profile-position fallback
  /// Progress and decisions during bring-up ("node 1: ... cyclic synchronous position").
  std::function<void(const std::string&)> log;
};

struct AxisStatus {
  int node = 0;
  std::string device_name;
  io::canopen::Mode mode = io::canopen::Mode::cyclic_synchronous_position;
  std::uint16_t statusword = 0;
  io::canopen::NmtState nmt = io::canopen::NmtState::boot_up;
  std::int32_t home_counts = 0;
  std::int32_t actual_counts = 0;
  std::int32_t target_counts = 0;
  std::uint32_t faults = 0;  ///< hal::stage_fault bits
  std::uint64_t tpdos = 0;   ///< TPDO1 received since activate()
  std::uint64_t late_tpdos = 0;
  std::int64_t last_heartbeat_ns = 0;
};

class CanopenStage final : public MotionStage {
 public:
  /// `bus` and `clock` must outlive the stage. Node ids are checked (1..127, distinct).
  CanopenStage(io::CanSocket& bus, const Clock& clock, StageConfig config);
  ~CanopenStage() override;
  CanopenStage(const CanopenStage&) = delete;
  CanopenStage& operator=(const CanopenStage&) = delete;

  [[nodiscard]] Status configure() override;
  [[nodiscard]] Status activate() override;
  [[nodiscard]] Status deactivate() noexcept override;
  void finalize() noexcept override;
  [[nodiscard]] LifecycleState state() const noexcept override { return lifecycle_.state(); }
  [[nodiscard]] Status command_position(const Vec3& position_m) noexcept override;
  [[nodiscard]] Status read(StageState& out) noexcept override;

  [[nodiscard]] const std::array<AxisStatus, 3>& axes() const noexcept { return axes_; }
  /// The full text of the first fault or failure (Status reasons are truncated); empty if none.
  [[nodiscard]] const std::string& fault_text() const noexcept { return fault_text_; }
  [[nodiscard]] std::uint64_t cycles() const noexcept { return cycles_; }
  /// Time from sending the last cycle's SYNC to the arrival of its last TPDO1 (ns; -1 when one
  /// was missing).
  [[nodiscard]] std::int64_t last_reply_ns() const noexcept { return last_reply_ns_; }
  [[nodiscard]] const StageConfig& config() const noexcept { return config_; }
  /// Counts per metre.
  [[nodiscard]] double scale() const noexcept { return config_.counts_per_mm * 1000.0; }

 private:
  [[nodiscard]] int axis_of(int node) const noexcept;
  void on_frame(const can_frame& f) noexcept;
  void drain() noexcept;
  [[nodiscard]] Status fail(const std::string& text);
  [[nodiscard]] Status trip(int axis, std::uint32_t fault_bit, const char* fmt, ...) noexcept
      __attribute__((format(printf, 4, 5)));
  void stop_all_axes() noexcept;
  [[nodiscard]] Status configure_node(int axis);
  [[nodiscard]] Status enable_node(int axis);
  [[nodiscard]] Status check_health() noexcept;
  [[nodiscard]] can_frame rpdo1(int axis, std::uint16_t controlword) const noexcept;
  void log(const std::string& s) const;

  io::CanSocket& bus_;
  const Clock& clock_;
  StageConfig config_;
  Lifecycle lifecycle_;
  std::array<AxisStatus, 3> axes_{};
  std::array<bool, 3> booted_{};
  std::array<bool, 3> tpdo_this_cycle_{};
  std::array<int, 3> missed_{};
  std::array<std::int32_t, 3> previous_counts_{};
  std::array<std::int64_t, 3> emcy_{};  ///< pending EMCY code per axis (-1 none)
  bool pp_toggle_ = false;
  bool tripped_ = false;
  std::string fault_text_;
  std::uint64_t cycles_ = 0;
  std::array<double, 3> velocity_mps_{};
  std::array<bool, 3> confirmed_operational_{};  ///< an operational heartbeat or a TPDO seen since NMT start
  std::int64_t sample_time_ns_ = 0;
  std::int64_t last_reply_ns_ = -1;
};

}  // namespace ts::hal::canopen
