#include "ts/hal/qla/qla_arm_io.hpp"

#include <algorithm>
#include <cstdio>

#include "ts/firmware_bridge/block_layout.hpp"

namespace ts::hal::qla {
namespace {

namespace reg = fw::qla;

std::string describe_found(const std::vector<fw::BoardInfo>& found) {
  std::string s;
  for (const fw::BoardInfo& b : found) {
    s += (s.empty() ? "" : ", ") + std::to_string(b.board_id);
  }
  return s.empty() ? "none" : s;
}

}  // namespace

QlaArmIO::QlaArmIO(QlaArmIOOptions options, const Clock& clock)
    : options_(options), clock_(clock), port_(options.port) {}

Status QlaArmIO::configure(const ArmIOConfig& config) {
  if (Status s = life_.can_configure(); !s.is_ok()) {
    return s;
  }
  const std::string where = port_.target_text();
  if (config.board_ids.empty() || config.board_ids.size() > static_cast<std::size_t>(kMaxBoardsPerArm)) {
    return Status::error("%s: %zu boards configured; an arm has 1 to %d", config.arm_name.c_str(),
                         config.board_ids.size(), kMaxBoardsPerArm);
  }
  const auto ticks = reg::watchdog::ticks_from_ns(config.watchdog_ns);
  if (config.watchdog_ns != 0 && !ticks) {
    return Status::error("%s: watchdog period %lld ns is outside (0, 341 ms]", config.arm_name.c_str(),
                         static_cast<long long>(config.watchdog_ns));
  }
  if (Status s = port_.discover(found_); !s.is_ok()) {
    return s;
  }
  std::vector<Board> boards;
  int firmware = -1;
  for (const std::uint8_t id : config.board_ids) {
    const auto it =
        std::find_if(found_.begin(), found_.end(), [&](const fw::BoardInfo& b) { return b.board_id == id; });
    if (it == found_.end()) {
      return Status::error(
          "%s: board %u not found on %s (found: %s); check the board ids (rotary switches) and "
          "--boards",
          config.arm_name.c_str(), static_cast<unsigned>(id), where.c_str(), describe_found(found_).c_str());
    }
    if (it->hardware != reg::kHardwareVersionQla1) {
      return Status::error("%s: board %u is a %s board; this backend drives QLA1 (Classic arm) boards",
                           config.arm_name.c_str(), static_cast<unsigned>(id), it->hardware_text().c_str());
    }
    const int fwrev = static_cast<int>(it->firmware);
    if (fwrev < fw::kMinFirmware || fwrev > fw::kMaxFirmware) {
      return Status::error(
          "%s: board %u runs firmware Rev %d; tissue-scan speaks Rev %d to %d: update the FPGA "
          "firmware",
          config.arm_name.c_str(), static_cast<unsigned>(id), fwrev, fw::kMinFirmware, fw::kMaxFirmware);
    }
    if (firmware >= 0 && (firmware == 7) != (fwrev == 7)) {
      return Status::error("%s: boards mix firmware Rev 7 and Rev %d; broadcast needs all 7 or all 8-9",
                           config.arm_name.c_str(), firmware == 7 ? fwrev : firmware);
    }
    firmware = std::max(firmware, fwrev);
    boards.push_back({id, it->node, 0, 0});
  }
  for (Board& b : boards) {
    b.rank = static_cast<int>(std::count_if(boards.begin(), boards.end(), [&](const Board& o) { return o.id < b.id; }));
  }
  // The watchdog, programmed and read back on every board.
  for (const Board& b : boards) {
    const std::uint32_t value = ticks.value_or(0);
    std::uint32_t back = 0xFFFFFFFF;
    const auto address = reg::board_address(reg::BoardReg::watchdog);
    if (!port_.write_quadlet(b.node, address, value).is_ok() ||
        !port_.read_quadlet_init(b.node, address, back).is_ok() || (back & 0xFFFF) != value) {
      return Status::error("%s: board %u: the watchdog could not be programmed (wrote %u, read back %s)",
                           config.arm_name.c_str(), static_cast<unsigned>(b.id), value,
                           back == 0xFFFFFFFF ? "nothing" : std::to_string(back & 0xFFFF).c_str());
    }
  }
  arm_name_ = config.arm_name;
  boards_ = std::move(boards);
  firmware_ = firmware;
  const std::int64_t now = clock_.now_ns();
  for (Board& b : boards_) {
    b.last_reply_ns = now;
  }
  life_.commit(LifecycleState::inactive);
  return Status::ok();
}

Status QlaArmIO::activate() {
  if (Status s = life_.can_activate(); !s.is_ok()) {
    return s;
  }
  life_.commit(LifecycleState::active);
  return Status::ok();
}

void QlaArmIO::amps_off_and_power_down() noexcept {
  const auto status = reg::board_address(reg::BoardReg::status);
  for (const Board& b : boards_) {
    (void)port_.write_quadlet(b.node, status, reg::status_write::kAllAmpsOff);
    (void)port_.write_quadlet(b.node, status, reg::status_write::board_power(false));
  }
}

Status QlaArmIO::deactivate() noexcept {
  if (Status s = life_.can_deactivate(); !s.is_ok()) {
    return s;
  }
  amps_off_and_power_down();
  life_.commit(LifecycleState::inactive);
  return Status::ok();
}

void QlaArmIO::finalize() noexcept {
  if (life_.state() == LifecycleState::finalized) {
    return;
  }
  if (life_.state() != LifecycleState::unconfigured) {
    amps_off_and_power_down();
  }
  life_.commit(LifecycleState::finalized);
}

Status QlaArmIO::read(ArmFeedback& out) noexcept {
  ++out.cycle;
  if (Status s = life_.can_read(); !s.is_ok()) {
    return s;
  }
  ++counters_.reads;
  out.board_count = static_cast<int>(boards_.size());
  const auto nq = static_cast<std::size_t>(fw::read_block_quads(firmware_));
  const std::int64_t share = options_.cycle_timeout_ns / static_cast<std::int64_t>(boards_.size());
  Status result = Status::ok();
  for (std::size_t i = 0; i < boards_.size(); ++i) {
    Board& b = boards_[i];
    BoardFeedback& fb = out.boards[i];
    fb.board_id = b.id;
    const std::span<std::uint32_t> quads(quads_.data(), nq);
    fw::ReadBlock block;
    const Status s = port_.read_block(b.node, 0, quads, share);
    const std::int64_t now = clock_.now_ns();
    if (!s.is_ok() || !fw::decode_read_block(quads, firmware_, block) || reg::status::board_id(block.status) != b.id) {
      fb.valid = false;
      ++counters_.stale_reads;
      if (now - b.last_reply_ns > options_.vanish_after_ns) {
        return Status::deactivate("%s: board %u has not answered for %lld ms: it is gone (link or power lost)",
                                  arm_name_.c_str(), static_cast<unsigned>(b.id),
                                  static_cast<long long>((now - b.last_reply_ns) / 1'000'000));
      }
      result.merge(Status::error("board %u: no valid reply this cycle", static_cast<unsigned>(b.id)));
      continue;
    }
    to_feedback(block, fb);
    fb.valid = true;
    fb.host_receive_ns = now;
    b.last_reply_ns = now;
  }
  return result;
}

Status QlaArmIO::write(const ArmCommand& cmd) noexcept {
  if (Status s = life_.can_command(); !s.is_ok()) {
    return s;
  }
  ++counters_.writes;
  if (cmd.board_count != static_cast<int>(boards_.size())) {
    return Status::error("write: %d board commands for %zu boards", cmd.board_count, boards_.size());
  }
  Status result = Status::ok();
  const auto per = static_cast<std::size_t>(fw::write_block_quads(firmware_));
  std::size_t filled = 0;
  for (std::size_t i = 0; i < boards_.size(); ++i) {
    const Board& b = boards_[i];
    const BoardCommand& c = cmd.boards[i];
    if (c.board_id != b.id) {
      return Status::error("write: command %zu is for board %u, the board there is %u", i,
                           static_cast<unsigned>(c.board_id), static_cast<unsigned>(b.id));
    }
    for (int a = 0; a < kAxesPerBoard; ++a) {
      if ((c.preload_mask >> a & 1u) == 0) {
        continue;
      }
      const auto word = reg::encoder::preload(c.preload_counts[static_cast<std::size_t>(a)]);
      if (!word) {
        result.merge(Status::error("board %u axis %d: preload %d counts is outside the 24-bit counter",
                                   static_cast<unsigned>(b.id), a + 1, c.preload_counts[static_cast<std::size_t>(a)]));
        continue;
      }
      result.merge(port_.write_quadlet(b.node, reg::axis_address(a + 1, reg::AxisReg::encoder_preload), *word));
    }
    const fw::WriteBlock wb = to_write_block(c);
    if (options_.protocol == fw::Protocol::sequential_read_write) {
      const std::span<std::uint32_t> q(write_quads_.data(), per);
      (void)fw::encode_write_block(wb, firmware_, q);
      if (Status s = port_.write_block(b.node, 0, q); !s.is_ok()) {
        ++counters_.failed_writes;
        result.merge(s);
      }
    } else {
      // The broadcast block: the boards' blocks in increasing board id (Rev 7 finds its slice by rank).
      const std::span<std::uint32_t> q(write_quads_.data() + static_cast<std::size_t>(b.rank) * per, per);
      (void)fw::encode_write_block(wb, firmware_, q);
      ++filled;
    }
  }
  if (options_.protocol == fw::Protocol::sequential_read_broadcast_write && filled > 0) {
    if (Status s = port_.write_block(fw::kBroadcastNode, 0, {write_quads_.data(), filled * per}); !s.is_ok()) {
      ++counters_.failed_writes;
      result.merge(s);
    }
  }
  return result;
}

}  // namespace ts::hal::qla
