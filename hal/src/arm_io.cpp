#include "ts/hal/arm_io.hpp"

namespace ts::hal {

void to_feedback(const fw::ReadBlock& block, BoardFeedback& out) noexcept {
  out.status = block.status;
  out.digital_inputs = block.digital_inputs;
  out.temperature = block.temperature;
  out.timestamp_ticks = block.timestamp;
  for (std::size_t i = 0; i < out.axes.size(); ++i) {
    const fw::AxisBlock& a = block.axes[i];
    AxisFeedback& f = out.axes[i];
    f.encoder_position = a.encoder_position;
    f.encoder_period = a.encoder_period;
    f.pot_bits = a.pot_bits;
    f.current_bits = a.current_bits;
    f.motor_status = a.motor_status;
  }
}

fw::WriteBlock to_write_block(const BoardCommand& cmd) noexcept {
  fw::WriteBlock b;
  b.board_id = cmd.board_id;
  for (int i = 0; i < kAxesPerBoard; ++i) {
    fw::qla::dac::Fields f;
    f.valid = (cmd.dac_valid >> i & 1u) != 0;
    f.value = cmd.dac_bits[static_cast<std::size_t>(i)];
    b.dac[static_cast<std::size_t>(i)] = fw::qla::dac::pack(f);
  }
  std::uint32_t control = 0;
  if (cmd.board_power != Switch::keep) {
    control |= fw::qla::status_write::board_power(cmd.board_power == Switch::on);
  }
  if (cmd.safety_relay != Switch::keep) {
    control |= fw::qla::status_write::safety_relay(cmd.safety_relay == Switch::on);
  }
  if (cmd.amp_mask != 0) {
    control |= fw::qla::status_write::amp_enable(cmd.amp_mask, cmd.amp_enable);
  }
  b.control = control;
  return b;
}

}  // namespace ts::hal
