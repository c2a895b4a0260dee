#include "ts/hal/canopen/stage.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include "ts/core/errno_text.hpp"
#include "ts/hal/canopen/sdo_client.hpp"
#include "ts/hal/clock.hpp"

namespace ts::hal::canopen {
namespace co = io::canopen;
namespace {

std::int64_t monotonic_ns() { return hal::RealClock().now_ns(); }

std::string hex(std::uint32_t v, int digits) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%0*X", digits, v);
  return b;
}

/// The interpolation period as 0x60C2 wants it: value * 10^exponent seconds, value 1..255.
std::pair<std::uint8_t, std::int8_t> interpolation_period(double rate_hz) {
  const double period_s = 1.0 / rate_hz;
  for (int e = -3; e >= -5; --e) {
    const double v = period_s / std::pow(10.0, e);
    if (std::lround(v) >= 1 && std::lround(v) <= 255) {
      return {static_cast<std::uint8_t>(std::lround(v)), static_cast<std::int8_t>(e)};
    }
  }
  return {1, -3};
}

}  // namespace

CanopenStage::CanopenStage(io::CanSocket& bus, const Clock& clock, StageConfig config)
    : bus_(bus), clock_(clock), config_(std::move(config)) {
  for (std::size_t i = 0; i < 3; ++i) {
    const int n = config_.nodes[i];
    if (!co::valid_node(n) || std::count(config_.nodes.begin(), config_.nodes.end(), n) != 1) {
      throw std::invalid_argument("motion stage: node id " + std::to_string(n) +
                                  " is outside 1..127 or given twice (three distinct ids, x,y,z)");
    }
    axes_[i].node = n;
  }
  if (!(config_.rate_hz >= 1.0 && config_.rate_hz <= 1000.0)) {
    throw std::invalid_argument("motion stage: SYNC rate " + std::to_string(config_.rate_hz) +
                                " Hz is outside 1..1000 Hz");
  }
  if (!(config_.counts_per_mm > 0.0)) {
    throw std::invalid_argument("motion stage: counts per mm must be positive");
  }
  emcy_.fill(-1);
}

CanopenStage::~CanopenStage() { finalize(); }

void CanopenStage::log(const std::string& s) const {
  if (config_.log) {
    config_.log(s);
  }
}

int CanopenStage::axis_of(int node) const noexcept {
  for (int i = 0; i < 3; ++i) {
    if (axes_[static_cast<std::size_t>(i)].node == node) {
      return i;
    }
  }
  return -1;
}

void CanopenStage::on_frame(const can_frame& f) noexcept {
  if ((f.can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG | CAN_EFF_FLAG)) != 0) {
    return;
  }
  const canid_t id = f.can_id & CAN_SFF_MASK;
  if (const auto hb = co::parse_heartbeat(f)) {
    const int a = axis_of(hb->node);
    if (a >= 0) {
      auto& ax = axes_[static_cast<std::size_t>(a)];
      ax.last_heartbeat_ns = clock_.now_ns();
      ax.nmt = hb->state;
      if (hb->state == co::NmtState::boot_up) {
        booted_[static_cast<std::size_t>(a)] = true;
      }
      if (hb->state == co::NmtState::operational) {
        confirmed_operational_[static_cast<std::size_t>(a)] = true;
      }
    }
    return;
  }
  if (const auto e = co::parse_emcy(f)) {
    const int a = axis_of(e->node);
    if (a >= 0 && e->code != 0) {
      emcy_[static_cast<std::size_t>(a)] = e->code;
    }
    return;
  }
  for (std::size_t a = 0; a < 3; ++a) {
    if (id == co::tpdo(1, axes_[a].node) && f.can_dlc >= 6) {
      auto& ax = axes_[a];
      ax.statusword = static_cast<std::uint16_t>(f.data[0] | f.data[1] << 8);
      std::uint32_t p = 0;
      std::memcpy(&p, f.data + 2, 4);
      ax.actual_counts = static_cast<std::int32_t>(p);
      ++ax.tpdos;
      tpdo_this_cycle_[a] = true;
      confirmed_operational_[a] = true;
      sample_time_ns_ = clock_.now_ns();
      return;
    }
  }
}

void CanopenStage::drain() noexcept {
  can_frame f{};
  while (bus_.receive(f, nullptr, 0) == 1) {
    on_frame(f);
  }
}

Status CanopenStage::fail(const std::string& text) {
  if (fault_text_.empty()) {
    fault_text_ = text;
  }
  return Status::error("%s", text.c_str());
}

Status CanopenStage::trip(int axis, std::uint32_t fault_bit, const char* fmt, ...) noexcept {
  char text[256];
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(text, sizeof text, fmt, ap);
  va_end(ap);
  if (!tripped_) {
    tripped_ = true;
    fault_text_ = text;
    stop_all_axes();
  }
  if (axis >= 0) {
    axes_[static_cast<std::size_t>(axis)].faults |= fault_bit;
  }
  return Status::deactivate("%s", text);
}

can_frame CanopenStage::rpdo1(int axis, std::uint16_t controlword) const noexcept {
  const auto& ax = axes_[static_cast<std::size_t>(axis)];
  const auto t = static_cast<std::uint32_t>(ax.target_counts);
  return io::make_can_frame(co::rpdo(1, ax.node),
                            {static_cast<std::uint8_t>(controlword), static_cast<std::uint8_t>(controlword >> 8),
                             static_cast<std::uint8_t>(t), static_cast<std::uint8_t>(t >> 8),
                             static_cast<std::uint8_t>(t >> 16), static_cast<std::uint8_t>(t >> 24)});
}

void CanopenStage::stop_all_axes() noexcept {
  // Quick stop on every axis at its present position, actuated by the SYNC that follows.
  for (int a = 0; a < 3; ++a) {
    axes_[static_cast<std::size_t>(a)].target_counts = axes_[static_cast<std::size_t>(a)].actual_counts;
    (void)bus_.send(rpdo1(a, co::controlword::kQuickStop));
  }
  (void)bus_.send(co::sync_frame());
  bus_.flush();
}

// --- configure ----------------------------------------------------------------------------------

Status CanopenStage::configure() {
  if (const Status s = lifecycle_.can_configure(); !s) {
    return s;
  }
  fault_text_.clear();
  booted_ = {};
  drain();
  for (const auto& ax : axes_) {
    if (bus_.send(co::nmt(co::NmtCommand::reset_communication, ax.node)) != 0) {
      return fail("CAN bus " + bus_.name() + ": cannot send NMT reset communication (" + ts::errno_text(errno).c_str() +
                  ")");
    }
  }
  const std::int64_t deadline = monotonic_ns() + config_.boot_timeout_ns;
  while (std::count(booted_.begin(), booted_.end(), true) < 3) {
    const std::int64_t left = deadline - monotonic_ns();
    if (left <= 0) {
      break;
    }
    can_frame f{};
    const int r = bus_.receive(f, nullptr, left);
    if (r < 0) {
      return fail("CAN bus " + bus_.name() + ": receive failed (" + ts::errno_text(-r).c_str() + ")");
    }
    if (r == 1) {
      on_frame(f);
    }
  }
  for (std::size_t a = 0; a < 3; ++a) {
    if (!booted_[a]) {
      char b[200];
      std::snprintf(b, sizeof b,
                    "node %d (%c axis) sent no boot-up within %.0f ms of NMT reset: check power, wiring, node id, "
                    "bitrate",
                    axes_[a].node, static_cast<char>('x' + a), static_cast<double>(config_.boot_timeout_ns) * 1e-6);
      return fail(b);
    }
  }
  for (int a = 0; a < 3; ++a) {
    if (const Status s = configure_node(a); !s) {
      return s;
    }
  }
  lifecycle_.commit(LifecycleState::inactive);
  return Status::ok();
}

Status CanopenStage::configure_node(int axis) {
  auto& ax = axes_[static_cast<std::size_t>(axis)];
  SdoClient sdo(bus_, ax.node, config_.sdo_timeout_ns);
  sdo.set_other_frames([this](const can_frame& f) { on_frame(f); });
  auto check = [&](const Status& s) { return s ? Status::ok() : fail(std::string(s.reason())); };

  std::uint32_t type = 0;
  if (const Status s = sdo.read_u32(co::kDeviceType, 0, type); !s) {
    return check(s);
  }
  if ((type & 0xFFFF) != co::kProfileCia402) {
    return fail("node " + std::to_string(ax.node) + ": device type " + hex(type, 8) +
                " is not a CiA 402 drive (0x1000 bits 0-15 must be 402)");
  }
  std::vector<std::uint8_t> name;
  ax.device_name = sdo.read(co::kDeviceName, 0, name) ? std::string(name.begin(), name.end()) : "(unnamed)";

  // Mode of operation: cyclic synchronous position, else profile position.
  auto write = [&](std::uint16_t index, std::uint8_t sub, std::uint32_t value, int bytes) {
    return check(sdo.write(index, sub, value, bytes));
  };
  ax.mode = co::Mode::cyclic_synchronous_position;
  Status written = Status::ok();
  if (const Status csp = sdo.write(co::kModesOfOperation, 0, 8, 1); !csp) {
    if (sdo.last_abort() == co::kAbortTimeout) {
      return check(csp);
    }
    log("node " + std::to_string(ax.node) + ": cyclic synchronous position refused (" + std::string(csp.reason()) +
        "); falling back to profile position");
    ax.mode = co::Mode::profile_position;
    const auto v = static_cast<std::uint32_t>(std::lround(config_.pp_velocity_mm_s * config_.counts_per_mm));
    written = write(co::kModesOfOperation, 0, 1, 1);
    written = written ? write(co::kProfileVelocity, 0, v, 4) : written;
    written = written ? write(co::kProfileAcceleration, 0, 10 * v, 4) : written;
  } else {
    const auto [value, exponent] = interpolation_period(config_.rate_hz);
    written = write(co::kInterpolationPeriod, 1, value, 1);
    written = written ? write(co::kInterpolationPeriod, 2, static_cast<std::uint8_t>(exponent), 1) : written;
  }
  const auto window =
      static_cast<std::uint32_t>(std::lround(config_.following_error_window_mm * config_.counts_per_mm));
  written = written ? write(co::kFollowingErrorWindow, 0, window, 4) : written;
  written = written ? write(co::kHeartbeatProducer, 0, config_.heartbeat_producer_ms, 2) : written;
  if (!written) {
    return written;
  }

  // PDOs: only RPDO1 and TPDO1, both synchronous.
  for (int n = 2; n <= 4; ++n) {
    for (const auto& [index, cob] : {std::pair{co::rpdo_communication(n), co::rpdo(n, ax.node)},
                                     std::pair{co::tpdo_communication(n), co::tpdo(n, ax.node)}}) {
      const Status s = sdo.write(index, 1, co::kPdoInvalid | cob, 4);
      if (!s && sdo.last_abort() != co::kAbortNoObject && sdo.last_abort() != co::kAbortNoSubindex) {
        return check(s);
      }
    }
  }
  struct PdoPlan {
    std::uint16_t communication, mapping;
    canid_t cob;
    std::uint32_t entries[2];
  };
  const PdoPlan plans[2] = {
      {co::rpdo_communication(1),
       co::rpdo_mapping(1),
       co::rpdo(1, ax.node),
       {co::mapping_entry(co::kControlword, 0, 16), co::mapping_entry(co::kTargetPosition, 0, 32)}},
      {co::tpdo_communication(1),
       co::tpdo_mapping(1),
       co::tpdo(1, ax.node),
       {co::mapping_entry(co::kStatusword, 0, 16), co::mapping_entry(co::kPositionActual, 0, 32)}}};
  for (const PdoPlan& p : plans) {
    const std::pair<std::uint16_t, std::uint8_t> steps_object[] = {
        {p.communication, 1}, {p.mapping, 0},       {p.mapping, 1},      {p.mapping, 2},
        {p.mapping, 0},       {p.communication, 2}, {p.communication, 1}};
    const std::uint32_t steps_value[] = {co::kPdoInvalid | p.cob, 0,    p.entries[0], p.entries[1], 2,
                                         co::kTransmitEverySync,  p.cob};
    const int steps_bytes[] = {4, 1, 4, 4, 1, 1, 4};
    for (int i = 0; i < 7; ++i) {
      if (const Status w = write(steps_object[i].first, steps_object[i].second, steps_value[i], steps_bytes[i]); !w) {
        return w;
      }
    }
  }
  std::uint32_t sw = 0;
  if (const Status s = sdo.read_u32(co::kStatusword, 0, sw); !s) {
    return check(s);
  }
  ax.statusword = static_cast<std::uint16_t>(sw);
  log("node " + std::to_string(ax.node) + " (" + static_cast<char>('x' + axis) + " axis): '" + ax.device_name +
      "', CiA 402, " +
      (ax.mode == co::Mode::cyclic_synchronous_position ? "cyclic synchronous position" : "profile position") +
      ", heartbeat " + std::to_string(config_.heartbeat_producer_ms) + " ms, " +
      co::to_string(co::drive_state(ax.statusword)));
  return Status::ok();
}

// --- activate / deactivate -------------------------------------------------------------------------

Status CanopenStage::enable_node(int axis) {
  auto& ax = axes_[static_cast<std::size_t>(axis)];
  SdoClient sdo(bus_, ax.node, config_.sdo_timeout_ns);
  sdo.set_other_frames([this](const can_frame& f) { on_frame(f); });
  auto check = [&](const Status& s) { return s ? Status::ok() : fail(std::string(s.reason())); };
  std::uint32_t v = 0;
  if (const Status s = sdo.read_u32(co::kStatusword, 0, v); !s) {
    return check(s);
  }
  co::DriveState state = co::drive_state(static_cast<std::uint16_t>(v));
  if (state == co::DriveState::fault) {
    // Fault reset needs a rising edge of bit 7.
    if (const Status s = sdo.write(co::kControlword, 0, co::controlword::kDisableVoltage, 2); !s) {
      return check(s);
    }
  }
  std::uint32_t actual = 0;
  if (const Status s = sdo.read_u32(co::kPositionActual, 0, actual); !s) {
    return check(s);
  }
  if (const Status s = sdo.write(co::kTargetPosition, 0, actual, 4); !s) {
    return check(s);
  }
  for (int step = 0; step < 8; ++step) {
    const auto cw = co::next_controlword_towards_enabled(state);
    if (!cw) {
      break;
    }
    if (const Status s = sdo.write(co::kControlword, 0, *cw, 2); !s) {
      return check(s);
    }
    const co::DriveState before = state;
    const std::int64_t deadline = monotonic_ns() + config_.state_change_timeout_ns;
    for (;;) {
      if (const Status s = sdo.read_u32(co::kStatusword, 0, v); !s) {
        return check(s);
      }
      state = co::drive_state(static_cast<std::uint16_t>(v));
      if (state != before) {
        break;
      }
      if (monotonic_ns() > deadline) {
        return fail("node " + std::to_string(ax.node) + ": still '" + co::to_string(state) + "' " +
                    std::to_string(config_.state_change_timeout_ns / 1'000'000) + " ms after controlword " +
                    hex(*cw, 4) + " (statusword " + hex(v, 4) + ")");
      }
    }
    if (state == co::DriveState::fault) {
      std::uint32_t code = 0;
      (void)sdo.read_u32(co::kErrorCode, 0, code);
      return fail("node " + std::to_string(ax.node) + ": fault while enabling, error code " + hex(code, 4) + " (" +
                  co::describe_emcy(static_cast<std::uint16_t>(code)) + ")");
    }
  }
  if (state != co::DriveState::operation_enabled) {
    return fail("node " + std::to_string(ax.node) + ": could not reach operation enabled (now '" +
                co::to_string(state) + "')");
  }
  ax.statusword = static_cast<std::uint16_t>(v);
  if (const Status s = sdo.read_u32(co::kPositionActual, 0, actual); !s) {
    return check(s);
  }
  ax.home_counts = ax.actual_counts = ax.target_counts = static_cast<std::int32_t>(actual);
  return Status::ok();
}

Status CanopenStage::activate() {
  if (const Status s = lifecycle_.can_activate(); !s) {
    return s;
  }
  tripped_ = false;
  fault_text_.clear();
  emcy_.fill(-1);
  for (int a = 0; a < 3; ++a) {
    axes_[static_cast<std::size_t>(a)].faults = 0;
    if (const Status s = enable_node(a); !s) {
      for (int b = 0; b <= a; ++b) {  // amplifiers off on the ones already enabled
        SdoClient sdo(bus_, axes_[static_cast<std::size_t>(b)].node, config_.sdo_timeout_ns);
        (void)sdo.write(co::kControlword, 0, co::controlword::kShutdown, 2);
      }
      return s;
    }
  }
  const std::int64_t now = clock_.now_ns();
  for (std::size_t a = 0; a < 3; ++a) {
    auto& ax = axes_[a];
    ax.tpdos = ax.late_tpdos = 0;
    ax.last_heartbeat_ns = now;
    previous_counts_[a] = ax.home_counts;
    velocity_mps_[a] = 0.0;
    missed_[a] = 0;
    confirmed_operational_[a] = false;
    (void)bus_.send(co::nmt(co::NmtCommand::start, ax.node));
    ax.nmt = co::NmtState::operational;
  }
  bus_.flush();
  cycles_ = 0;
  sample_time_ns_ = now;
  lifecycle_.commit(LifecycleState::active);
  log("drives enabled at home (" + std::to_string(axes_[0].home_counts) + ", " + std::to_string(axes_[1].home_counts) +
      ", " + std::to_string(axes_[2].home_counts) + ") counts; NMT start");
  return Status::ok();
}

Status CanopenStage::deactivate() noexcept {
  if (lifecycle_.state() != LifecycleState::active) {
    return lifecycle_.can_deactivate();
  }
  Status result;
  for (auto& ax : axes_) {
    SdoClient sdo(bus_, ax.node, config_.sdo_timeout_ns);
    sdo.set_other_frames([this](const can_frame& f) { on_frame(f); });
    const Status s = sdo.write(co::kControlword, 0, co::controlword::kShutdown, 2);
    if (!s && (ax.faults & stage_fault::kCommunication) == 0) {
      result.merge(Status::error("%.*s", static_cast<int>(s.reason().size()), s.reason().data()));
    }
    (void)bus_.send(co::nmt(co::NmtCommand::pre_operational, ax.node));
  }
  bus_.flush();
  lifecycle_.commit(LifecycleState::inactive);
  return result;
}

void CanopenStage::finalize() noexcept {
  if (lifecycle_.state() == LifecycleState::finalized) {
    return;
  }
  if (lifecycle_.state() == LifecycleState::active) {
    (void)deactivate();
  }
  if (lifecycle_.state() != LifecycleState::unconfigured) {
    for (const auto& ax : axes_) {
      (void)bus_.send(co::nmt(co::NmtCommand::stop, ax.node));
    }
    bus_.flush();
  }
  lifecycle_.commit(LifecycleState::finalized);
}

// --- cyclic ----------------------------------------------------------------------------------------

Status CanopenStage::check_health() noexcept {
  const std::int64_t now = clock_.now_ns();
  for (int a = 0; a < 3; ++a) {
    const auto& ax = axes_[static_cast<std::size_t>(a)];
    const std::int64_t code = emcy_[static_cast<std::size_t>(a)];
    const co::DriveState ds = co::drive_state(ax.statusword);
    if (code >= 0 || ds == co::DriveState::fault || ds == co::DriveState::fault_reaction_active) {
      const auto c = static_cast<std::uint16_t>(code >= 0 ? code : 0);
      const std::string text = code >= 0 ? co::describe_emcy(c) : std::string("statusword fault bit");
      const bool following = c == 0x8611 || (ax.statusword & co::statusword::kFollowingError) != 0;
      return trip(a, following ? stage_fault::kFollowingError : stage_fault::kDriveFault,
                  "node %d (%c axis): drive fault, EMCY 0x%04X (%s); all axes stopped", ax.node, 'x' + a, c,
                  text.c_str());
    }
    if (ds != co::DriveState::operation_enabled && ax.tpdos > 0) {
      return trip(a, stage_fault::kDriveFault, "node %d (%c axis): drive left operation enabled (now %s)", ax.node,
                  'x' + a, co::to_string(ds).c_str());
    }
    if (now - ax.last_heartbeat_ns > config_.heartbeat_timeout_ns) {
      return trip(a, stage_fault::kCommunication,
                  "node %d (%c axis): heartbeat lost (none for %.0f ms, timeout %.0f ms); all axes stopped", ax.node,
                  'x' + a, static_cast<double>(now - ax.last_heartbeat_ns) * 1e-6,
                  static_cast<double>(config_.heartbeat_timeout_ns) * 1e-6);
    }
    if (confirmed_operational_[static_cast<std::size_t>(a)] && ax.nmt != co::NmtState::operational) {
      return trip(a, stage_fault::kCommunication, "node %d (%c axis): left NMT operational (now %s)", ax.node, 'x' + a,
                  co::to_string(ax.nmt).c_str());
    }
    if (missed_[static_cast<std::size_t>(a)] >= config_.max_missed_tpdos) {
      return trip(a, stage_fault::kCommunication, "node %d (%c axis): no TPDO1 for %d SYNC cycles", ax.node, 'x' + a,
                  missed_[static_cast<std::size_t>(a)]);
    }
  }
  return Status::ok();
}

Status CanopenStage::command_position(const Vec3& position_m) noexcept {
  if (const Status s = lifecycle_.can_command(); !s) {
    return s;
  }
  if (tripped_) {
    return Status::deactivate("%s", fault_text_.c_str());
  }
  if (!position_m.allFinite()) {
    return Status::error("motion stage: commanded position is not finite");
  }
  drain();
  if (const Status s = check_health(); !s) {
    return s;
  }
  std::array<std::int32_t, 3> targets{};
  for (std::size_t a = 0; a < 3; ++a) {
    const double t = static_cast<double>(axes_[a].home_counts) + std::round(position_m[static_cast<int>(a)] * scale());
    if (std::abs(t) > static_cast<double>(std::numeric_limits<std::int32_t>::max())) {
      return Status::error("motion stage: %c target %.3f m is beyond the drive's position range",
                           static_cast<char>('x' + a), position_m[static_cast<int>(a)]);
    }
    targets[a] = static_cast<std::int32_t>(t);
  }
  tpdo_this_cycle_ = {};
  for (int a = 0; a < 3; ++a) {
    auto& ax = axes_[static_cast<std::size_t>(a)];
    ax.target_counts = targets[static_cast<std::size_t>(a)];
    std::uint16_t cw = co::controlword::kEnableOperation;
    if (ax.mode == co::Mode::profile_position) {
      cw |= co::controlword::kChangeImmediately | (pp_toggle_ ? co::controlword::kNewSetpoint : 0);
    }
    const int r = bus_.send(rpdo1(a, cw));
    if (r != 0 && r != -ENOBUFS) {
      return trip(-1, 0, "CAN bus %s: send failed (%s); all axes stopped", bus_.name().c_str(),
                  ts::errno_text(-r).c_str());
    }
  }
  pp_toggle_ = !pp_toggle_;
  if (const int r = bus_.send(co::sync_frame()); r != 0 && r != -ENOBUFS) {
    return trip(-1, 0, "CAN bus %s: send failed (%s); all axes stopped", bus_.name().c_str(),
                ts::errno_text(-r).c_str());
  }
  ++cycles_;
  // Collect this SYNC's TPDOs within the reply budget.
  const std::int64_t sync_sent = monotonic_ns();
  const std::int64_t deadline = sync_sent + static_cast<std::int64_t>(0.4e9 / config_.rate_hz);
  while (std::count(tpdo_this_cycle_.begin(), tpdo_this_cycle_.end(), true) < 3) {
    const std::int64_t left = deadline - monotonic_ns();
    if (left <= 0) {
      break;
    }
    can_frame f{};
    const int r = bus_.receive(f, nullptr, left);
    if (r < 0) {
      return trip(-1, 0, "CAN bus %s: receive failed (%s); all axes stopped", bus_.name().c_str(),
                  ts::errno_text(-r).c_str());
    }
    if (r == 1) {
      on_frame(f);
    }
  }
  last_reply_ns_ =
      std::count(tpdo_this_cycle_.begin(), tpdo_this_cycle_.end(), true) == 3 ? monotonic_ns() - sync_sent : -1;
  const double dt = 1.0 / config_.rate_hz;
  for (std::size_t a = 0; a < 3; ++a) {
    auto& ax = axes_[a];
    if (tpdo_this_cycle_[a]) {
      missed_[a] = 0;
      velocity_mps_[a] = static_cast<double>(ax.actual_counts - previous_counts_[a]) / scale() / dt;
      previous_counts_[a] = ax.actual_counts;
    } else {
      ++missed_[a];
      ++ax.late_tpdos;
    }
  }
  return check_health();
}

Status CanopenStage::read(StageState& out) noexcept {
  if (const Status s = lifecycle_.can_read(); !s) {
    return s;
  }
  drain();
  for (std::size_t a = 0; a < 3; ++a) {
    const auto& ax = axes_[a];
    out.position_m[static_cast<int>(a)] = static_cast<double>(ax.actual_counts - ax.home_counts) / scale();
    out.velocity_mps[static_cast<int>(a)] = velocity_mps_[a];
    out.enabled[a] = co::drive_state(ax.statusword) == co::DriveState::operation_enabled && !tripped_;
    out.faults[a] = ax.faults;
  }
  out.time_ns = sample_time_ns_;
  if (tripped_) {
    return Status::deactivate("%s", fault_text_.c_str());
  }
  return Status::ok();
}

}  // namespace ts::hal::canopen
