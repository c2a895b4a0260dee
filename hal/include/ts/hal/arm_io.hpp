// hal::ArmIO: the arm's FPGA1394/QLA boards, bits in and bits out.
//
// The boards only read sensors and drive currents; all arm control (conversions, PID, safety)
// runs in control/. ArmIO therefore exposes exactly what the boards expose, per board and per axis,
// as raw words (see ts/firmware_bridge/qla_registers.hpp for every field and scaling):
//   feedback: encoder position (24-bit offset binary + overflow), encoder period (velocity word),
//             pot and motor-current ADC words, motor status (Rev 8+), status register, digital
//             inputs, temperature, the board's timestamp and the host's receive time;
//   command:  DAC words (current-mode bits, 0x8000 = 0 A) with per-axis valid/enable, amplifier
//             enables, board power, safety relay; every write refreshes the board watchdog.
// Backends: hal/mock (simulated boards in front of the PSM plant) and hal/qla (the real boards over
// firmware_bridge). Both behave identically at this boundary.
//
// Real-time contract: read() and write() are called from the servo thread at rates::kServo; they
// use only the preallocated structures passed in, never allocate, never block longer than
// rates::kBoardCycleTimeout_ns, never throw, and report through Status:
//   ok          the data is fresh / the command was sent;
//   error       this cycle failed (timeout, malformed reply): `valid` is false for the boards
//               concerned; the caller may extrapolate for up to rates::kMaxStaleReads cycles;
//   deactivate  the boards cannot continue (link lost, power lost); the caller must fault.
// Lifecycle (ts/hal/lifecycle.hpp): configure() discovers and checks the boards and programs the
// watchdog (unconfigured -> inactive); reads are allowed from inactive on; write() is refused with
// error outside active; deactivate() and finalize() switch amplifiers and board power off.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ts/core/rates.hpp"
#include "ts/core/status.hpp"
#include "ts/firmware_bridge/block_layout.hpp"
#include "ts/firmware_bridge/qla_registers.hpp"
#include "ts/hal/lifecycle.hpp"

namespace ts::hal {

/// Boards of one arm; a Classic PSM uses two (ids 6 and 7 by dVRK convention).
inline constexpr int kMaxBoardsPerArm = 2;
inline constexpr int kAxesPerBoard = fw::qla::kAxesPerBoard;

struct AxisFeedback {
  std::uint32_t encoder_position = fw::qla::encoder::kMidRange;  ///< raw: bits 23-0 offset binary, 24 overflow
  std::uint32_t encoder_period = 0;     ///< raw velocity word (Rev 7+: 26-bit period at 49.152 MHz, flags 31-27)
  std::uint16_t pot_bits = 0;           ///< potentiometer ADC, 4.5 V / 65536 per bit nominal
  std::uint16_t current_bits = 0x8000;  ///< motor current ADC, 12.5 A / 65536 per bit, -6.25 A offset nominal
  std::uint32_t motor_status = 0;       ///< Rev 8+ motor status word (amp on, safety trip, last command)
};

struct BoardFeedback {
  std::uint8_t board_id = 0;
  bool valid = false;                 ///< false: no fresh data this cycle (fields hold the last values)
  std::uint32_t status = 0;           ///< status register (fw::qla::status)
  std::uint32_t digital_inputs = 0;   ///< home/limit switches, encoder lines, clutch/tool bits
  std::uint32_t temperature = 0;      ///< two 8-bit sensors, 0.5 degC per bit
  std::uint32_t timestamp_ticks = 0;  ///< 49.152 MHz ticks since the previous block read
  std::int64_t host_receive_ns = 0;   ///< Clock time at which the host received this board's data
  std::array<AxisFeedback, kAxesPerBoard> axes{};
};

/// One read of every board of the arm. Preallocated by the caller; read() overwrites it.
struct ArmFeedback {
  int board_count = 0;
  std::array<BoardFeedback, kMaxBoardsPerArm> boards{};
  std::uint64_t cycle = 0;  ///< incremented by every read() call
};

/// Tri-state request for a board-level output.
enum class Switch : std::uint8_t { keep, on, off };

struct BoardCommand {
  std::uint8_t board_id = 0;
  /// DAC words per axis; sent only when `dac_valid` has the axis' bit (bit 0 = axis 1).
  std::array<std::uint16_t, kAxesPerBoard> dac_bits{fw::qla::dac::kZeroCurrent, fw::qla::dac::kZeroCurrent,
                                                    fw::qla::dac::kZeroCurrent, fw::qla::dac::kZeroCurrent};
  std::uint8_t dac_valid = 0;
  /// Amplifier enables for the axes in `amp_mask` set to the bits of `amp_enable`.
  std::uint8_t amp_mask = 0;
  std::uint8_t amp_enable = 0;
  Switch board_power = Switch::keep;
  Switch safety_relay = Switch::keep;
  /// Encoder preloads for the axes in `preload_mask` (bit 0 = axis 1): the board's counter is set to
  /// these signed counts ([-2^23, 2^23)), as the dVRK does from the potentiometers at start-up.
  std::uint8_t preload_mask = 0;
  std::array<std::int32_t, kAxesPerBoard> preload_counts{};
};

/// One write to every board of the arm. Preallocated by the caller.
struct ArmCommand {
  int board_count = 0;
  std::array<BoardCommand, kMaxBoardsPerArm> boards{};
};

/// PSM1's board ids (6 and 7). Built element by element: GCC 12 warns (maybe-uninitialized, a false
/// positive) on a braced {6, 7} default member initializer once it is inlined into a temporary.
[[nodiscard]] inline std::vector<std::uint8_t> psm1_board_ids() {
  std::vector<std::uint8_t> ids(2);
  ids[0] = 6;
  ids[1] = 7;
  return ids;
}

/// Configuration handed to configure(): which boards, and the watchdog period to program.
struct ArmIOConfig {
  std::string arm_name = "PSM1";
  std::vector<std::uint8_t> board_ids = psm1_board_ids();
  std::int64_t watchdog_ns = rates::kBoardWatchdog_ns;  ///< 0 disables (experts only), max 341 ms
};

/// activate(): commands accepted from now on (powers nothing by itself). deactivate() and
/// finalize(): amplifiers off, board power off.
class ArmIO : public Device {
 public:
  /// Opens the link, finds every board of `config`, checks hardware/firmware versions and programs
  /// the watchdog. Returns error naming the board and what was found on failure (state unchanged).
  [[nodiscard]] virtual Status configure(const ArmIOConfig& config) = 0;

  /// Fills `out` with the boards' latest data (board order as in ArmIOConfig::board_ids).
  [[nodiscard]] virtual Status read(ArmFeedback& out) noexcept = 0;
  /// Sends `cmd` (board order as in ArmIOConfig::board_ids); refreshes the boards' watchdog.
  [[nodiscard]] virtual Status write(const ArmCommand& cmd) noexcept = 0;
};

/// Board feedback from a decoded real-time block (the same for every backend); `valid`, the id and
/// the host receive time are the caller's.
void to_feedback(const fw::ReadBlock& block, BoardFeedback& out) noexcept;
/// The real-time block write for a command: DAC quads with their valid bits, and the status-register
/// word (masked fields) for power, relay and amplifier enables, 0 when none is asked for.
[[nodiscard]] fw::WriteBlock to_write_block(const BoardCommand& cmd) noexcept;

}  // namespace ts::hal
