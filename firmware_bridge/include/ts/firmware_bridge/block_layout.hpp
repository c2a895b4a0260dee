// Real-time block layouts of a 4-axis QLA (dvrk_protocol.md section 3) and the encoder velocity
// word (section 3, EncoderVelocity.cpp facts).
//
// Block read at address 0, quadlets:
//   0 timestamp (49.152 MHz ticks since the previous block read)   1 status   2 digital inputs
//   3 temperature   4-7 pot<<16|current per axis   8-11 encoder position   12-15 encoder period
//   16-19 QTR1 (Rev 7+)   20-23 QTR5 (Rev 7+)   24-27 running counter (Rev 7+)   28-31 motor status (Rev 8+)
//   => 20 quadlets before Rev 7, 28 for Rev 7, 32 for Rev 8/9.
// Block write at address 0: Rev 7 [DAC1..DAC4, control] (5 quadlets); Rev 8/9 [header, DAC1..DAC4,
// control] (6), header = board_id << 8 | 6. A broadcast write concatenates the boards' blocks in
// increasing board id.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "ts/firmware_bridge/qla_registers.hpp"

namespace ts::fw {

/// Firmware revisions this bridge speaks (block writes need Rev 7+; Rev 1-6 are refused).
inline constexpr int kMinFirmware = 7;
inline constexpr int kMaxFirmware = 9;

[[nodiscard]] constexpr int read_block_quads(int firmware) noexcept {
  return firmware < 7 ? 20 : firmware == 7 ? 28 : 32;
}
[[nodiscard]] constexpr int write_block_quads(int firmware) noexcept {
  return firmware < 7 ? 0 : firmware == 7 ? 5 : 6;
}

struct AxisBlock {
  std::uint16_t pot_bits = 0;
  std::uint16_t current_bits = 0x8000;
  std::uint32_t encoder_position = qla::encoder::kMidRange;
  std::uint32_t encoder_period = 0;
  std::uint32_t qtr1 = 0;
  std::uint32_t qtr5 = 0;
  std::uint32_t running = 0;
  std::uint32_t motor_status = 0;
};

struct ReadBlock {
  std::uint32_t timestamp = 0;
  std::uint32_t status = 0;
  std::uint32_t digital_inputs = 0;
  std::uint32_t temperature = 0;
  std::array<AxisBlock, qla::kAxesPerBoard> axes{};
};

/// Writes the block for `firmware` into out (which must hold read_block_quads(firmware));
/// returns the quadlet count, or 0 if out is too small.
std::size_t encode_read_block(const ReadBlock& b, int firmware, std::span<std::uint32_t> out) noexcept;
/// Parses a block; false unless quads.size() == read_block_quads(firmware). Fields the revision
/// does not carry are left zero.
[[nodiscard]] bool decode_read_block(std::span<const std::uint32_t> quads, int firmware, ReadBlock& out) noexcept;

struct WriteBlock {
  std::uint8_t board_id = 0;                            ///< Rev 8+: carried in the header quadlet
  std::array<std::uint32_t, qla::kAxesPerBoard> dac{};  ///< qla::dac::pack() words
  std::uint32_t control = 0;                            ///< a status-register write word (0 = no change)
};

std::size_t encode_write_block(const WriteBlock& b, int firmware, std::span<std::uint32_t> out) noexcept;

/// Finds board `board_id`'s block inside a (possibly broadcast) block write. Rev 8+: walks the
/// header quadlets (each says its board and size); Rev 7: takes slice `rank` (the board's position
/// among the boards in use, by increasing id). False when the block is malformed or lacks it.
[[nodiscard]] bool find_write_block(std::span<const std::uint32_t> quads, int firmware, std::uint8_t board_id, int rank,
                                    WriteBlock& out) noexcept;

/// Encoder period word, Rev 7+: bits 25-0 period (49.152 MHz ticks per full quadrature cycle),
/// 31 overflow, 30 direction (1 = positive), 29 direction change, 28 encoder error, 27 partial.
struct VelocityWord {
  std::uint32_t period_ticks = 0;
  bool overflow = false;
  bool positive = true;
  bool direction_change = false;
  bool encoder_error = false;
  bool partial = false;
};
inline constexpr std::uint32_t kMaxPeriodTicks = (1u << 26) - 1;
[[nodiscard]] VelocityWord decode_velocity(std::uint32_t word) noexcept;
[[nodiscard]] std::uint32_t encode_velocity(const VelocityWord& v) noexcept;
/// Velocity in encoder counts per second: 4 / (period * Tclk), signed; 0 on overflow or a
/// direction change.
[[nodiscard]] double velocity_counts_per_s(const VelocityWord& v) noexcept;
/// The word a board reports for a velocity (counts/s): overflow when slower than one quadrature
/// cycle per kMaxPeriodTicks.
[[nodiscard]] VelocityWord velocity_word_for(double counts_per_s) noexcept;

}  // namespace ts::fw
