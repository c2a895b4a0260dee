#include "ts/firmware_bridge/block_layout.hpp"

#include <algorithm>
#include <cmath>

namespace ts::fw {

std::size_t encode_read_block(const ReadBlock& b, int firmware, std::span<std::uint32_t> out) noexcept {
  const auto n = static_cast<std::size_t>(read_block_quads(firmware));
  if (out.size() < n) {
    return 0;
  }
  out[0] = b.timestamp;
  out[1] = b.status;
  out[2] = b.digital_inputs;
  out[3] = b.temperature;
  for (std::size_t i = 0; i < qla::kAxesPerBoard; ++i) {
    const AxisBlock& a = b.axes[i];
    out[4 + i] = qla::adc::pack(a.pot_bits, a.current_bits);
    out[8 + i] = a.encoder_position;
    out[12 + i] = a.encoder_period;
    out[16 + i] = a.qtr1;  // Rev < 7: frequency/acceleration data; the emulator reports QTR1 there
    if (firmware >= 7) {
      out[20 + i] = a.qtr5;
      out[24 + i] = a.running;
    }
    if (firmware >= 8) {
      out[28 + i] = a.motor_status;
    }
  }
  return n;
}

bool decode_read_block(std::span<const std::uint32_t> q, int firmware, ReadBlock& out) noexcept {
  if (q.size() != static_cast<std::size_t>(read_block_quads(firmware))) {
    return false;
  }
  out = ReadBlock{};
  out.timestamp = q[0];
  out.status = q[1];
  out.digital_inputs = q[2];
  out.temperature = q[3];
  for (std::size_t i = 0; i < qla::kAxesPerBoard; ++i) {
    AxisBlock& a = out.axes[i];
    a.pot_bits = qla::adc::pot_bits(q[4 + i]);
    a.current_bits = qla::adc::current_bits(q[4 + i]);
    a.encoder_position = q[8 + i];
    a.encoder_period = q[12 + i];
    a.qtr1 = q[16 + i];
    if (firmware >= 7) {
      a.qtr5 = q[20 + i];
      a.running = q[24 + i];
    }
    if (firmware >= 8) {
      a.motor_status = q[28 + i];
    }
  }
  return true;
}

std::size_t encode_write_block(const WriteBlock& b, int firmware, std::span<std::uint32_t> out) noexcept {
  const auto n = static_cast<std::size_t>(write_block_quads(firmware));
  if (n == 0 || out.size() < n) {
    return 0;
  }
  std::size_t k = 0;
  if (firmware >= 8) {
    out[k++] = static_cast<std::uint32_t>(b.board_id) << 8 | static_cast<std::uint32_t>(n);
  }
  for (const std::uint32_t d : b.dac) {
    out[k++] = d;
  }
  out[k++] = b.control;
  return n;
}

bool find_write_block(std::span<const std::uint32_t> q, int firmware, std::uint8_t board_id, int rank,
                      WriteBlock& out) noexcept {
  const auto n = static_cast<std::size_t>(write_block_quads(firmware));
  if (n == 0) {
    return false;
  }
  std::size_t pos = 0;
  if (firmware >= 8) {
    while (pos < q.size()) {
      const std::uint32_t header = q[pos];
      const std::size_t size = header & 0xFF;
      if (size < 2 || pos + size > q.size()) {
        return false;  // a header that claims more than the block holds
      }
      if (((header >> 8) & 0xFF) == board_id) {
        if (size != n) {
          return false;
        }
        break;
      }
      pos += size;
    }
    if (pos >= q.size()) {
      return false;
    }
    ++pos;  // skip the header
  } else {
    if (rank < 0 || (static_cast<std::size_t>(rank) + 1) * n > q.size()) {
      return false;
    }
    pos = static_cast<std::size_t>(rank) * n;
  }
  out.board_id = board_id;
  for (std::size_t i = 0; i < qla::kAxesPerBoard; ++i) {
    out.dac[i] = q[pos + i];
  }
  out.control = q[pos + qla::kAxesPerBoard];
  return true;
}

VelocityWord decode_velocity(std::uint32_t w) noexcept {
  return {w & kMaxPeriodTicks, (w >> 31 & 1u) != 0, (w >> 30 & 1u) != 0,
          (w >> 29 & 1u) != 0, (w >> 28 & 1u) != 0, (w >> 27 & 1u) != 0};
}

std::uint32_t encode_velocity(const VelocityWord& v) noexcept {
  return (v.period_ticks & kMaxPeriodTicks) | (v.overflow ? 1u << 31 : 0u) | (v.positive ? 1u << 30 : 0u) |
         (v.direction_change ? 1u << 29 : 0u) | (v.encoder_error ? 1u << 28 : 0u) | (v.partial ? 1u << 27 : 0u);
}

double velocity_counts_per_s(const VelocityWord& v) noexcept {
  if (v.overflow || v.direction_change || v.period_ticks == 0) {
    return 0.0;
  }
  const double cps = 4.0 * qla::kSysClock_Hz / static_cast<double>(v.period_ticks);
  return v.positive ? cps : -cps;
}

VelocityWord velocity_word_for(double counts_per_s) noexcept {
  VelocityWord v;
  v.positive = counts_per_s >= 0.0;
  const double speed = std::abs(counts_per_s);
  const double ticks = speed > 0.0 ? 4.0 * qla::kSysClock_Hz / speed : HUGE_VAL;
  if (!(ticks < static_cast<double>(kMaxPeriodTicks))) {
    v.overflow = true;
    v.period_ticks = kMaxPeriodTicks;
  } else {
    v.period_ticks = std::max<std::uint32_t>(1, static_cast<std::uint32_t>(std::lround(ticks)));
  }
  return v;
}

}  // namespace ts::fw
