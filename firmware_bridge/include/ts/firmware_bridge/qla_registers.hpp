// FPGA1394/QLA register map, bit fields and raw scalings (firmware Rev 7-9, 4-axis QLA).
// Facts from ../shared/research/dvrk_protocol.md sections 2-4 (mechatronics-firmware Constants.v,
// BoardRegs*.v, MotorChannelQLA.v; mechatronics-software AmpIO.cpp). These are wire facts shared by
// the codec, the board emulator, hal::ArmIO's raw feedback and the simulated plant.
#pragma once

#include <cstdint>
#include <optional>

namespace ts::fw::qla {

inline constexpr int kAxesPerBoard = 4;
inline constexpr int kMaxBoards = 16;
/// FPGA system clock: timestamps, DOUT timing; the watchdog counts in 256-tick units.
inline constexpr double kSysClock_Hz = 49.152e6;
inline constexpr std::uint32_t kHardwareVersionQla1 = 0x514C4131;  // "QLA1"

/// Board registers (address space 0, channel 0).
enum class BoardReg : std::uint16_t {
  status = 0,
  phy_request = 1,
  phy_response = 2,
  watchdog = 3,
  hardware_version = 4,
  temperature = 5,
  digital_out = 6,
  firmware_version = 7,
  prom_command = 8,
  prom_result = 9,
  digital_inputs = 10,
  ip_address = 11,
  ethernet_status = 12,
  dallas_status = 13,
  io_expander = 14,
  git_description = 15,
};

/// Axis registers: address = (axis << 4) | offset, axis 1..4.
enum class AxisReg : std::uint16_t {
  adc = 0,
  dac = 1,
  encoder_preload = 4,
  encoder_position = 5,
  encoder_period = 6,
  qtr1 = 7,
  dout_pwm = 8,
  qtr5 = 9,
  running_counter = 10,
  motor_config = 11,
  motor_status = 12,
};

[[nodiscard]] constexpr std::uint16_t board_address(BoardReg r) noexcept { return static_cast<std::uint16_t>(r); }
/// Register address of axis `axis` (1-based, as on the board) and offset `r`.
[[nodiscard]] constexpr std::uint16_t axis_address(int axis, AxisReg r) noexcept {
  return static_cast<std::uint16_t>((axis & 0xF) << 4 | static_cast<std::uint16_t>(r));
}

/// Status register, read view (QLA).
namespace status {
inline constexpr std::uint32_t kWatchdogTimeout = 1u << 23;
inline constexpr std::uint32_t kQuadDac = 1u << 22;
inline constexpr std::uint32_t kMotorVoltageGood = 1u << 19;
inline constexpr std::uint32_t kBoardPowerEnable = 1u << 18;
inline constexpr std::uint32_t kSafetyRelayClosed = 1u << 17;
inline constexpr std::uint32_t kSafetyRelayCommanded = 1u << 16;
inline constexpr std::uint32_t kMotorSupplyFault = 1u << 15;
inline constexpr std::uint32_t kSafetyLineFeedback = 1u << 14;
[[nodiscard]] constexpr int axis_count(std::uint32_t s) noexcept { return static_cast<int>(s >> 28); }
[[nodiscard]] constexpr int board_id(std::uint32_t s) noexcept { return static_cast<int>((s >> 24) & 0xF); }
/// Amplifier on (1) per axis, bit 0 = axis 1.
[[nodiscard]] constexpr std::uint32_t amps_on(std::uint32_t s) noexcept { return (s >> 8) & 0xF; }
/// Current safety-check trip per axis.
[[nodiscard]] constexpr std::uint32_t safety_trips(std::uint32_t s) noexcept { return (s >> 4) & 0xF; }
/// Amplifier enable requested per axis.
[[nodiscard]] constexpr std::uint32_t amps_requested(std::uint32_t s) noexcept { return s & 0xF; }
}  // namespace status

/// Status register, write view: each state bit has a mask bit; unmasked fields are unchanged.
namespace status_write {
[[nodiscard]] constexpr std::uint32_t board_power(bool on) noexcept { return (1u << 19) | (on ? 1u << 18 : 0u); }
[[nodiscard]] constexpr std::uint32_t safety_relay(bool on) noexcept { return (1u << 17) | (on ? 1u << 16 : 0u); }
/// Amplifier enables for the axes in `mask` (bit 0 = axis 1) set to the matching bits of `enable`.
[[nodiscard]] constexpr std::uint32_t amp_enable(std::uint32_t mask, std::uint32_t enable) noexcept {
  return ((mask & 0xF) << 8) | (enable & mask & 0xF);
}
inline constexpr std::uint32_t kAllAmpsOff = 0x00000F00;
inline constexpr std::uint32_t kAllAmpsOn = 0x00000F0F;
}  // namespace status_write

/// Encoder position word: bits 23-0 offset binary (0x800000 = 0), bit 24 overflow.
namespace encoder {
inline constexpr std::uint32_t kMidRange = 0x800000;
inline constexpr std::int32_t kMinCounts = -(1 << 23);
inline constexpr std::int32_t kMaxCounts = (1 << 23) - 1;
[[nodiscard]] constexpr std::int32_t to_counts(std::uint32_t word) noexcept {
  return static_cast<std::int32_t>(word & 0xFFFFFFu) - static_cast<std::int32_t>(kMidRange);
}
[[nodiscard]] constexpr bool overflow(std::uint32_t word) noexcept { return (word & (1u << 24)) != 0; }
/// Preload register value for a signed count; nullopt outside [-2^23, 2^23).
[[nodiscard]] constexpr std::optional<std::uint32_t> preload(std::int32_t counts) noexcept {
  if (counts < kMinCounts || counts > kMaxCounts) {
    return std::nullopt;
  }
  return static_cast<std::uint32_t>(counts + static_cast<std::int32_t>(kMidRange));
}
}  // namespace encoder

/// ADC quadlet per axis: pot in bits 31-16, motor current in bits 15-0.
namespace adc {
[[nodiscard]] constexpr std::uint16_t pot_bits(std::uint32_t word) noexcept {
  return static_cast<std::uint16_t>(word >> 16);
}
[[nodiscard]] constexpr std::uint16_t current_bits(std::uint32_t word) noexcept {
  return static_cast<std::uint16_t>(word & 0xFFFF);
}
[[nodiscard]] constexpr std::uint32_t pack(std::uint16_t pot, std::uint16_t current) noexcept {
  return static_cast<std::uint32_t>(pot) << 16 | current;
}
/// Nominal scalings (a dVRK IO configuration refines them with per-axis calibrated offsets).
inline constexpr double kPotVoltsPerBit = 4.5 / 65536.0;
inline constexpr double kCurrentAmpsPerBit = 12.5 / 65536.0;
inline constexpr double kCurrentAmpsOffset = -6.25;
}  // namespace adc

/// DAC quadlet of the real-time block write (Rev 8 layout; Rev 7 ignores bits 29-24).
namespace dac {
inline constexpr std::uint16_t kZeroCurrent = 0x8000;
inline constexpr double kBitsPerAmp = 32768.0 / 6.25;  // 5242.88 bits/A, +-6.25 A
enum class ControlMode : std::uint8_t { current = 0, voltage = 1 };
struct Fields {
  bool valid = false;         ///< value latched only if set
  bool enable_valid = false;  ///< Rev 8: bit 28 applies (per-axis amplifier enable)
  bool enable = false;
  ControlMode mode = ControlMode::current;
  std::uint16_t value = kZeroCurrent;
};
[[nodiscard]] constexpr std::uint32_t pack(const Fields& f) noexcept {
  return (f.valid ? 1u << 31 : 0u) | (f.enable_valid ? 1u << 29 : 0u) | (f.enable ? 1u << 28 : 0u) |
         (static_cast<std::uint32_t>(f.mode) & 0xF) << 24 | f.value;
}
[[nodiscard]] constexpr Fields unpack(std::uint32_t q) noexcept {
  return {(q >> 31 & 1u) != 0, (q >> 29 & 1u) != 0, (q >> 28 & 1u) != 0, static_cast<ControlMode>(q >> 24 & 0xF),
          static_cast<std::uint16_t>(q & 0xFFFF)};
}
}  // namespace dac

/// Watchdog register: bits 15-0 = period in 256 / 49.152 MHz (5.2083 us) units; 0 disables.
namespace watchdog {
inline constexpr double kSecondsPerTick = 256.0 / kSysClock_Hz;
/// Register value for a period in nanoseconds, nullopt if it is not in (0, 341 ms].
[[nodiscard]] constexpr std::optional<std::uint16_t> ticks_from_ns(std::int64_t period_ns) noexcept {
  const double ticks = static_cast<double>(period_ns) * 1e-9 / kSecondsPerTick;
  if (period_ns <= 0 || ticks > 65535.5) {
    return std::nullopt;
  }
  return static_cast<std::uint16_t>(ticks + 0.5);  // NOLINT(bugprone-incorrect-roundings): ticks > 0, constexpr
}
[[nodiscard]] constexpr std::int64_t ns_from_ticks(std::uint16_t ticks) noexcept {
  return static_cast<std::int64_t>(ticks * kSecondsPerTick * 1e9 + 0.5);  // NOLINT(bugprone-incorrect-roundings): >= 0
}
}  // namespace watchdog

/// Temperature register (5, block quadlet 3): two 8-bit sensors at 0.5 degC per bit, sensor 0 in
/// bits 15-8 (by axes 1-2), sensor 1 in bits 7-0 (by axes 3-4).
namespace temperature {
inline constexpr double kDegCPerBit = 0.5;
[[nodiscard]] constexpr int shift(int sensor) noexcept { return sensor == 0 ? 8 : 0; }
[[nodiscard]] constexpr double sensor_C(std::uint32_t word, int sensor) noexcept {
  return kDegCPerBit * static_cast<double>((word >> shift(sensor)) & 0xFFu);
}
/// `word` with `sensor` reading `degC` (rounded to the bit, clamped to 0..127.5 degC).
[[nodiscard]] constexpr std::uint32_t with_sensor(std::uint32_t word, int sensor, double degC) noexcept {
  const double bits = degC / kDegCPerBit + 0.5;
  const std::uint32_t b = bits <= 0.0 ? 0u : bits >= 255.0 ? 255u : static_cast<std::uint32_t>(bits);
  return (word & ~(0xFFu << shift(sensor))) | b << shift(sensor);
}
}  // namespace temperature

}  // namespace ts::fw::qla
