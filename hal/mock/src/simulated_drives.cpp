#include "ts/hal/mock/simulated_drives.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <ctime>
#include <mutex>
#include <random>
#include <stdexcept>
#include <thread>

#include "ts/hal/clock.hpp"
#include "ts/io/canopen.hpp"

namespace ts::hal::mock {
namespace co = io::canopen;
namespace {

std::int64_t monotonic_ns() { return hal::RealClock().now_ns(); }

struct Pdo {
  std::uint32_t cob = co::kPdoInvalid;
  std::uint8_t type = co::kTransmitAsync;
  std::uint8_t count = 0;
  std::array<std::uint32_t, 8> map{};
  [[nodiscard]] bool valid() const { return (cob & co::kPdoInvalid) == 0; }
};

struct Refusal {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint32_t code;
};

constexpr std::uint32_t kOk = 0;

/// Objects a PDO may carry, with their length in bits; rx = written by the master (RPDO).
bool mappable(std::uint32_t entry, bool rx) {
  const auto index = static_cast<std::uint16_t>(entry >> 16);
  const auto sub = static_cast<std::uint8_t>(entry >> 8);
  const auto bits = static_cast<std::uint8_t>(entry);
  if (sub != 0) {
    return false;
  }
  if (rx) {
    return (index == co::kControlword && bits == 16) || (index == co::kTargetPosition && bits == 32) ||
           (index == co::kModesOfOperation && bits == 8);
  }
  return (index == co::kStatusword && bits == 16) || (index == co::kPositionActual && bits == 32) ||
         (index == co::kFollowingErrorActual && bits == 32) || (index == co::kModesDisplay && bits == 8) ||
         (index == co::kErrorCode && bits == 16);
}

/// One drive: object dictionary, NMT, SDO server, PDOs and the CiA 402 axis.
struct Drive {
  int node = 0;
  SimDriveOptions opt;
  io::CanSocket* bus = nullptr;

  // Communication.
  co::NmtState nmt = co::NmtState::pre_operational;
  std::uint16_t heartbeat_ms = 0;
  std::int64_t next_heartbeat_ns = 0;
  std::array<Pdo, 4> rpdo{}, tpdo{};
  std::array<bool, 4> rpdo_pending{};
  std::array<can_frame, 4> rpdo_frame{};
  std::array<std::array<std::uint8_t, 8>, 4> tpdo_last{};
  std::array<bool, 4> tpdo_sent{};
  // Segmented upload in progress.
  bool uploading = false;
  std::size_t upload_pos = 0;
  bool upload_toggle = false;

  // CiA 402.
  co::DriveState state = co::DriveState::switch_on_disabled;
  std::uint16_t controlword = 0;
  std::vector<std::uint16_t> controlwords;
  std::int8_t mode = 0;
  double position = 0.0;
  std::int32_t target_od = 0;        ///< 0x607A as last written
  std::int32_t target_actuated = 0;  ///< CSP: what the axis moves towards; PP: the accepted set-point
  bool setpoint_ack = false;
  std::uint32_t following_window = 10'000;
  bool following_error = false;
  std::uint32_t profile_velocity = 10'000;
  std::uint32_t profile_acceleration = 100'000;
  std::uint8_t interp_value = 10;
  std::int8_t interp_exponent = -3;
  std::uint16_t error_code = 0;
  std::uint8_t error_register = 0;

  // Bench faults.
  std::uint64_t syncs = 0;
  std::uint64_t fault_at = 0;
  std::uint16_t fault_code = 0;
  std::uint64_t silence_at = 0;
  bool silent = false;
  std::vector<Refusal> refused;

  void send(const can_frame& f) const {
    if (!silent) {
      (void)bus->send(f);
    }
  }

  void reset_communication(std::int64_t now) {
    for (int i = 0; i < 4; ++i) {
      rpdo[static_cast<std::size_t>(i)] = Pdo{};
      tpdo[static_cast<std::size_t>(i)] = Pdo{};
      rpdo[static_cast<std::size_t>(i)].cob = co::rpdo(i + 1, node) | (i == 0 ? 0u : co::kPdoInvalid);
      tpdo[static_cast<std::size_t>(i)].cob = co::tpdo(i + 1, node) | (i == 0 ? 0u : co::kPdoInvalid);
    }
    rpdo[0].count = 1;  // CiA 402 defaults: RPDO1 = controlword, TPDO1 = statusword
    rpdo[0].map[0] = co::mapping_entry(co::kControlword, 0, 16);
    tpdo[0].count = 1;
    tpdo[0].map[0] = co::mapping_entry(co::kStatusword, 0, 16);
    rpdo_pending = {};
    tpdo_sent = {};
    heartbeat_ms = 0;
    uploading = false;
    nmt = co::NmtState::pre_operational;
    send(io::make_can_frame(co::kHeartbeatBase + static_cast<canid_t>(node), {0x00}));  // boot-up
    next_heartbeat_ns = now;
  }

  void reset_application(std::int64_t now) {
    state = co::DriveState::switch_on_disabled;
    controlword = 0;
    mode = 0;
    target_od = target_actuated = static_cast<std::int32_t>(std::lround(position));
    following_error = false;
    error_code = 0;
    error_register = 0;
    reset_communication(now);
  }

  [[nodiscard]] std::int32_t actual() const { return static_cast<std::int32_t>(std::lround(position)); }

  [[nodiscard]] std::uint16_t statusword() const {
    std::uint16_t s = 0;
    switch (state) {
      case co::DriveState::not_ready_to_switch_on:
        s = 0x0000;
        break;
      case co::DriveState::switch_on_disabled:
        s = 0x0040;
        break;
      case co::DriveState::ready_to_switch_on:
        s = 0x0021 | co::statusword::kVoltageEnabled;
        break;
      case co::DriveState::switched_on:
        s = 0x0023 | co::statusword::kVoltageEnabled;
        break;
      case co::DriveState::operation_enabled:
        s = 0x0027 | co::statusword::kVoltageEnabled;
        break;
      case co::DriveState::quick_stop_active:
        s = 0x0007 | co::statusword::kVoltageEnabled;
        break;
      case co::DriveState::fault_reaction_active:
        s = 0x000F;
        break;
      case co::DriveState::fault:
        s = 0x0008;
        break;
    }
    s |= co::statusword::kRemote;
    if (state == co::DriveState::operation_enabled && std::abs(position - target_actuated) < 0.5) {
      s |= co::statusword::kTargetReached;
    }
    if (setpoint_ack) {
      s |= co::statusword::kSetpointAck;
    }
    if (following_error) {
      s |= co::statusword::kFollowingError;
    }
    return s;
  }

  void enter_fault(std::uint16_t code) {
    state = co::DriveState::fault;
    error_code = code;
    error_register |= 0x01;
    target_od = target_actuated = actual();  // amplifier off: the axis stays where it is
    setpoint_ack = false;
    send(io::make_can_frame(
        co::kEmcyBase + static_cast<canid_t>(node),
        {static_cast<std::uint8_t>(code), static_cast<std::uint8_t>(code >> 8), error_register, 0, 0, 0, 0, 0}));
  }

  void apply_controlword(std::uint16_t cw) {
    if (cw != controlword || controlwords.empty()) {
      controlwords.push_back(cw);
    }
    const bool reset_edge =
        (cw & co::controlword::kFaultReset) != 0 && (controlword & co::controlword::kFaultReset) == 0;
    const bool setpoint_edge =
        (cw & co::controlword::kNewSetpoint) != 0 && (controlword & co::controlword::kNewSetpoint) == 0;
    controlword = cw;
    const bool disable_voltage = (cw & 0x0082) == 0x0000;
    const bool quick_stop = (cw & 0x0086) == 0x0002;
    const bool shutdown = (cw & 0x0087) == 0x0006;
    const bool switch_on = (cw & 0x008F) == 0x0007;
    const bool enable = (cw & 0x008F) == 0x000F;
    using S = co::DriveState;
    switch (state) {
      case S::fault:
        if (reset_edge) {
          state = S::switch_on_disabled;
          error_code = 0;
          error_register = 0;
          following_error = false;
          send(io::make_can_frame(co::kEmcyBase + static_cast<canid_t>(node), {0, 0, 0, 0, 0, 0, 0, 0}));
        }
        break;
      case S::switch_on_disabled:
        if (shutdown) {
          state = S::ready_to_switch_on;
        }
        break;
      case S::ready_to_switch_on:
        if (disable_voltage || quick_stop) {
          state = S::switch_on_disabled;
        } else if (switch_on) {
          state = S::switched_on;
        }
        break;
      case S::switched_on:
        if (disable_voltage || quick_stop) {
          state = S::switch_on_disabled;
        } else if (shutdown) {
          state = S::ready_to_switch_on;
        } else if (enable) {
          state = S::operation_enabled;
          target_actuated = actual();  // enabling never jumps
        }
        break;
      case S::operation_enabled:
        if (disable_voltage) {
          state = S::switch_on_disabled;
        } else if (quick_stop) {
          // Quick-stop option 2: stop on the ramp (instant here), then Switch On Disabled.
          target_od = target_actuated = actual();
          state = S::switch_on_disabled;
        } else if (shutdown) {
          state = S::ready_to_switch_on;
        } else if (switch_on) {
          state = S::switched_on;
        } else if (mode == static_cast<std::int8_t>(co::Mode::profile_position)) {
          if (setpoint_edge) {
            target_actuated = target_od;
            setpoint_ack = true;
          } else if ((cw & co::controlword::kNewSetpoint) == 0) {
            setpoint_ack = false;
          }
        }
        break;
      case S::quick_stop_active:
      case S::fault_reaction_active:
      case S::not_ready_to_switch_on:
        if (disable_voltage) {
          state = S::switch_on_disabled;
        }
        break;
    }
    if (state != S::operation_enabled) {
      setpoint_ack = false;
    }
  }

  // --- object dictionary -----------------------------------------------------------------------
  [[nodiscard]] const Refusal* refusal(std::uint16_t index, std::uint8_t sub) const {
    for (const auto& r : refused) {
      if (r.index == index && r.sub == sub) {
        return &r;
      }
    }
    return nullptr;
  }

  /// Reads an object of up to 4 bytes.
  std::uint32_t od_read(std::uint16_t index, std::uint8_t sub, std::uint32_t& v, int& bytes) const {
    auto u = [&](std::uint32_t value, int n) {
      v = value;
      bytes = n;
      return kOk;
    };
    auto pdo_param = [&](const Pdo& p, bool mapping) -> std::uint32_t {
      if (mapping) {
        if (sub == 0) {
          return u(p.count, 1);
        }
        return sub <= 8 ? u(p.map[sub - 1u], 4) : co::kAbortNoSubindex;
      }
      switch (sub) {
        case 0:
          return u(2, 1);
        case 1:
          return u(p.cob, 4);
        case 2:
          return u(p.type, 1);
        default:
          return co::kAbortNoSubindex;
      }
    };
    if (index >= 0x1400 && index <= 0x1403) {
      return pdo_param(rpdo[index - 0x1400u], false);
    }
    if (index >= 0x1600 && index <= 0x1603) {
      return pdo_param(rpdo[index - 0x1600u], true);
    }
    if (index >= 0x1800 && index <= 0x1803) {
      return pdo_param(tpdo[index - 0x1800u], false);
    }
    if (index >= 0x1A00 && index <= 0x1A03) {
      return pdo_param(tpdo[index - 0x1A00u], true);
    }
    if (index == co::kInterpolationPeriod) {
      switch (sub) {
        case 0:
          return u(2, 1);
        case 1:
          return u(interp_value, 1);
        case 2:
          return u(static_cast<std::uint8_t>(interp_exponent), 1);
        default:
          return co::kAbortNoSubindex;
      }
    }
    if (sub != 0) {
      return index == co::kDeviceName || index < 0x1000 ? co::kAbortNoObject : co::kAbortNoSubindex;
    }
    switch (index) {
      case co::kDeviceType:
        return u(0x00020000u | co::kProfileCia402, 4);  // servo drive, CiA 402
      case co::kErrorRegister:
        return u(error_register, 1);
      case co::kHeartbeatProducer:
        return u(heartbeat_ms, 2);
      case co::kErrorCode:
        return u(error_code, 2);
      case co::kControlword:
        return u(controlword, 2);
      case co::kStatusword:
        return u(statusword(), 2);
      case co::kModesOfOperation:
      case co::kModesDisplay:
        return u(static_cast<std::uint8_t>(mode), 1);
      case co::kPositionActual:
        return u(static_cast<std::uint32_t>(actual()), 4);
      case co::kFollowingErrorWindow:
        return u(following_window, 4);
      case co::kTargetPosition:
        return u(static_cast<std::uint32_t>(target_od), 4);
      case co::kProfileVelocity:
        return u(profile_velocity, 4);
      case co::kProfileAcceleration:
        return u(profile_acceleration, 4);
      case co::kFollowingErrorActual:
        return u(static_cast<std::uint32_t>(target_actuated - actual()), 4);
      case co::kSupportedModes:
        return u(co::kSupportsPp | (opt.supports_csp ? co::kSupportsCsp : 0u), 4);
      default:
        return co::kAbortNoObject;
    }
  }

  /// The size in bytes of a writable object, 0 if it is read-only, -1 if it does not exist.
  [[nodiscard]] int writable_size(std::uint16_t index, std::uint8_t sub) const {
    std::uint32_t v = 0;
    int n = 0;
    if (od_read(index, sub, v, n) != kOk || index == co::kDeviceName) {
      return index == co::kDeviceName && sub == 0 ? 0 : -1;
    }
    switch (index) {
      case co::kDeviceType:
      case co::kErrorRegister:
      case co::kErrorCode:
      case co::kStatusword:
      case co::kModesDisplay:
      case co::kPositionActual:
      case co::kFollowingErrorActual:
      case co::kSupportedModes:
        return 0;
      default:
        break;
    }
    if (sub == 0 && ((index >= 0x1400 && index <= 0x1403) || (index >= 0x1800 && index <= 0x1803) ||
                     index == co::kInterpolationPeriod)) {
      return 0;  // highest sub-index supported
    }
    return n;
  }

  std::uint32_t write_pdo(Pdo& p, bool rx, bool mapping, std::uint8_t sub, std::uint32_t v) {
    if (!mapping) {
      if (sub == 1) {
        const bool now_valid = (v & co::kPdoInvalid) == 0;
        if (p.valid() && now_valid && (v & 0x7FF) != (p.cob & 0x7FF)) {
          return co::kAbortValueRange;  // the COB-ID of a valid PDO cannot change
        }
        p.cob = v;
        return kOk;
      }
      if (v > 240 && v < 254) {
        return co::kAbortValueRange;
      }
      p.type = static_cast<std::uint8_t>(v);
      return kOk;
    }
    if (p.valid()) {
      return co::kAbortDeviceState;  // mapping changes need the PDO disabled first
    }
    if (sub == 0) {
      if (v > 8) {
        return co::kAbortValueRange;
      }
      int bits = 0;
      for (std::uint32_t i = 0; i < v; ++i) {
        if (!mappable(p.map[i], rx)) {
          return co::kAbortNotMappable;
        }
        bits += static_cast<int>(p.map[i] & 0xFF);
      }
      if (bits > 64) {
        return co::kAbortPdoLength;
      }
      p.count = static_cast<std::uint8_t>(v);
      return kOk;
    }
    if (p.count != 0) {
      return co::kAbortDeviceState;  // entries change only while the count is 0
    }
    if (!mappable(v, rx)) {
      return co::kAbortNotMappable;
    }
    p.map[sub - 1u] = v;
    return kOk;
  }

  /// Writes an object (SDO or PDO); returns an abort code.
  std::uint32_t od_write(std::uint16_t index, std::uint8_t sub, std::uint32_t v) {
    if (index >= 0x1400 && index <= 0x1403) {
      return write_pdo(rpdo[index - 0x1400u], true, false, sub, v);
    }
    if (index >= 0x1600 && index <= 0x1603) {
      return write_pdo(rpdo[index - 0x1600u], true, true, sub, v);
    }
    if (index >= 0x1800 && index <= 0x1803) {
      return write_pdo(tpdo[index - 0x1800u], false, false, sub, v);
    }
    if (index >= 0x1A00 && index <= 0x1A03) {
      return write_pdo(tpdo[index - 0x1A00u], false, true, sub, v);
    }
    switch (index) {
      case co::kHeartbeatProducer:
        heartbeat_ms = static_cast<std::uint16_t>(v);
        next_heartbeat_ns = monotonic_ns();
        return kOk;
      case co::kControlword:
        apply_controlword(static_cast<std::uint16_t>(v));
        return kOk;
      case co::kModesOfOperation: {
        const auto m = static_cast<std::int8_t>(v);
        if (m == static_cast<std::int8_t>(co::Mode::profile_position) ||
            (m == static_cast<std::int8_t>(co::Mode::cyclic_synchronous_position) && opt.supports_csp)) {
          mode = m;
          target_actuated = actual();
          return kOk;
        }
        return co::kAbortValueRange;
      }
      case co::kFollowingErrorWindow:
        following_window = v;
        return kOk;
      case co::kTargetPosition:
        target_od = static_cast<std::int32_t>(v);
        if (state != co::DriveState::operation_enabled) {
          target_actuated = actual();
        }
        return kOk;
      case co::kProfileVelocity:
        profile_velocity = v;
        return kOk;
      case co::kProfileAcceleration:
        profile_acceleration = v;
        return kOk;
      case co::kInterpolationPeriod:
        if (sub == 1) {
          if (v == 0) {
            return co::kAbortValueRange;
          }
          interp_value = static_cast<std::uint8_t>(v);
        } else {
          const auto e = static_cast<std::int8_t>(v);
          if (e < -6 || e > 0) {
            return co::kAbortValueRange;
          }
          interp_exponent = e;
        }
        return kOk;
      default:
        return co::kAbortNoObject;
    }
  }

  // --- services ---------------------------------------------------------------------------------
  void sdo_reply(std::initializer_list<std::uint8_t> d) const {
    send(io::make_can_frame(co::kSdoTxBase + static_cast<canid_t>(node), d));
  }
  void sdo_abort(std::uint16_t index, std::uint8_t sub, std::uint32_t code) {
    uploading = false;
    send(co::sdo_abort(node, index, sub, code, true));
  }

  void on_sdo(const can_frame& f) {
    if (f.can_dlc != 8) {
      return;  // CiA 301: SDO frames are always 8 bytes; a real server ignores others
    }
    const std::uint8_t cmd = f.data[0];
    const auto index = static_cast<std::uint16_t>(f.data[1] | f.data[2] << 8);
    const std::uint8_t sub = f.data[3];
    const std::uint8_t i0 = f.data[1], i1 = f.data[2];
    const int ccs = cmd >> 5;
    if (ccs == 4) {
      uploading = false;  // the client aborted
      return;
    }
    if (ccs == 3) {  // upload segment request
      const bool t = (cmd & 0x10) != 0;
      if (!uploading) {
        sdo_abort(0, 0, co::kAbortUnknownCommand);
        return;
      }
      if (t != upload_toggle) {
        sdo_abort(co::kDeviceName, 0, co::kAbortToggle);
        return;
      }
      const std::size_t n = std::min<std::size_t>(7, opt.name.size() - upload_pos);
      const bool last = upload_pos + n >= opt.name.size();
      can_frame r = io::make_can_frame(co::kSdoTxBase + static_cast<canid_t>(node), {0, 0, 0, 0, 0, 0, 0, 0});
      r.data[0] = static_cast<std::uint8_t>((t ? 0x10 : 0x00) | ((7 - n) << 1) | (last ? 1 : 0));
      std::memcpy(r.data + 1, opt.name.data() + upload_pos, n);
      send(r);
      upload_pos += n;
      upload_toggle = !upload_toggle;
      uploading = !last;
      return;
    }
    if (const Refusal* r = refusal(index, sub)) {
      if (r->code != 0) {
        sdo_abort(index, sub, r->code);
      }
      return;  // code 0: no answer at all
    }
    if (ccs == 1) {  // initiate download
      const bool expedited = (cmd & 0x02) != 0;
      const int size = (cmd & 0x01) != 0 ? 4 - ((cmd >> 2) & 3) : 4;
      const int expected = writable_size(index, sub);
      if (expected < 0) {
        sdo_abort(index, sub, co::kAbortNoObject);
      } else if (expected == 0) {
        sdo_abort(index, sub, co::kAbortReadOnly);
      } else if (!expedited || ((cmd & 0x01) != 0 && size != expected)) {
        sdo_abort(index, sub, co::kAbortLength);
      } else {
        std::uint32_t v = 0;
        std::memcpy(&v, f.data + 4, 4);
        if (expected < 4) {
          v &= (1u << (8 * expected)) - 1u;
        }
        if (const std::uint32_t code = od_write(index, sub, v); code != kOk) {
          sdo_abort(index, sub, code);
        } else {
          sdo_reply({0x60, i0, i1, sub, 0, 0, 0, 0});
        }
      }
      return;
    }
    if (ccs == 2) {  // initiate upload
      if (index == co::kDeviceName && sub == 0) {
        const auto n = static_cast<std::uint32_t>(opt.name.size());
        sdo_reply({0x41, i0, i1, sub, static_cast<std::uint8_t>(n), static_cast<std::uint8_t>(n >> 8), 0, 0});
        uploading = true;
        upload_pos = 0;
        upload_toggle = false;
        return;
      }
      std::uint32_t v = 0;
      int n = 0;
      if (const std::uint32_t code = od_read(index, sub, v, n); code != kOk) {
        sdo_abort(index, sub, code);
        return;
      }
      sdo_reply({static_cast<std::uint8_t>(0x43 | ((4 - n) << 2)), i0, i1, sub, static_cast<std::uint8_t>(v),
                 static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v >> 16),
                 static_cast<std::uint8_t>(v >> 24)});
      return;
    }
    sdo_abort(index, sub, co::kAbortUnknownCommand);
  }

  [[nodiscard]] can_frame pack(const Pdo& p) const {
    can_frame f{};
    f.can_id = p.cob & CAN_SFF_MASK;
    int byte = 0;
    for (int i = 0; i < p.count; ++i) {
      const std::uint32_t e = p.map[static_cast<std::size_t>(i)];
      std::uint32_t v = 0;
      int n = 0;
      (void)od_read(static_cast<std::uint16_t>(e >> 16), static_cast<std::uint8_t>(e >> 8), v, n);
      const int bytes = static_cast<int>(e & 0xFF) / 8;
      for (int b = 0; b < bytes && byte < 8; ++b) {
        f.data[byte++] = static_cast<std::uint8_t>(v >> (8 * b));
      }
    }
    f.can_dlc = static_cast<std::uint8_t>(byte);
    return f;
  }

  void actuate(const Pdo& p, const can_frame& f) {
    int need = 0;
    for (int i = 0; i < p.count; ++i) {
      need += static_cast<int>(p.map[static_cast<std::size_t>(i)] & 0xFF) / 8;
    }
    if (f.can_dlc < need) {
      // EMCY 0x8210: PDO not processed due to length error.
      send(io::make_can_frame(co::kEmcyBase + static_cast<canid_t>(node), {0x10, 0x82, error_register, 0, 0, 0, 0, 0}));
      return;
    }
    int byte = 0;
    for (int i = 0; i < p.count; ++i) {
      const std::uint32_t e = p.map[static_cast<std::size_t>(i)];
      const int bytes = static_cast<int>(e & 0xFF) / 8;
      std::uint32_t v = 0;
      for (int b = 0; b < bytes; ++b) {
        v |= static_cast<std::uint32_t>(f.data[byte++]) << (8 * b);
      }
      (void)od_write(static_cast<std::uint16_t>(e >> 16), static_cast<std::uint8_t>(e >> 8), v);
    }
  }

  void send_async_tpdos() {
    if (nmt != co::NmtState::operational) {
      return;
    }
    for (std::size_t i = 0; i < 4; ++i) {
      const Pdo& p = tpdo[i];
      if (!p.valid() || p.type < 254) {
        continue;
      }
      const can_frame f = pack(p);
      std::array<std::uint8_t, 8> d{};
      std::memcpy(d.data(), f.data, 8);
      if (!tpdo_sent[i] || d != tpdo_last[i]) {
        send(f);
        tpdo_last[i] = d;
        tpdo_sent[i] = true;
      }
    }
  }

  void on_sync() {
    if (nmt != co::NmtState::operational) {
      return;
    }
    ++syncs;
    if (silence_at != 0 && syncs >= silence_at) {
      silent = true;
      return;
    }
    // 1. The axis completes the interpolation period that this SYNC ends.
    const double dt = interp_value * std::pow(10.0, interp_exponent);
    if (state == co::DriveState::operation_enabled) {
      const bool pp = mode == static_cast<std::int8_t>(co::Mode::profile_position);
      const double vmax =
          pp ? std::min<double>(profile_velocity, opt.max_velocity_counts_s) : opt.max_velocity_counts_s;
      const double step = vmax * dt;
      const double d = target_actuated - position;
      position += std::clamp(d, -step, step);
      if (!pp && following_window != 0xFFFFFFFFu &&
          std::abs(static_cast<double>(target_actuated) - actual()) > following_window) {
        following_error = true;
        enter_fault(0x8611);
      }
    }
    if (fault_at != 0 && syncs >= fault_at && state != co::DriveState::fault) {
      fault_at = 0;
      enter_fault(fault_code);
    }
    // 2. Synchronous TPDOs sample now.
    for (const Pdo& p : tpdo) {
      if (p.valid() && p.type >= 1 && p.type <= 240 && syncs % p.type == 0) {
        send(pack(p));
      }
    }
    // 3. Synchronous RPDOs received since the last SYNC are actuated now.
    for (std::size_t i = 0; i < 4; ++i) {
      if (rpdo_pending[i]) {
        rpdo_pending[i] = false;
        actuate(rpdo[i], rpdo_frame[i]);
      }
    }
    if (state == co::DriveState::operation_enabled &&
        mode == static_cast<std::int8_t>(co::Mode::cyclic_synchronous_position)) {
      target_actuated = target_od;
    }
  }

  void on_nmt(const can_frame& f, std::int64_t now) {
    if (f.can_dlc < 2 || (f.data[1] != 0 && f.data[1] != node)) {
      return;
    }
    switch (static_cast<co::NmtCommand>(f.data[0])) {
      case co::NmtCommand::start:
        nmt = co::NmtState::operational;
        tpdo_sent = {};
        break;
      case co::NmtCommand::stop:
        nmt = co::NmtState::stopped;
        break;
      case co::NmtCommand::pre_operational:
        nmt = co::NmtState::pre_operational;
        break;
      case co::NmtCommand::reset_node:
        reset_application(now);
        break;
      case co::NmtCommand::reset_communication:
        reset_communication(now);
        break;
    }
  }

  void handle(const can_frame& f, std::int64_t now) {
    if (silent || (f.can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG | CAN_EFF_FLAG)) != 0) {
      return;
    }
    const canid_t id = f.can_id & CAN_SFF_MASK;
    if (id == co::kNmt) {
      on_nmt(f, now);
    } else if (id == co::kSync) {
      on_sync();
    } else if (nmt == co::NmtState::stopped) {
      return;  // stopped: NMT and heartbeat only
    } else if (id == co::kSdoRxBase + static_cast<canid_t>(node)) {
      on_sdo(f);
    } else if (nmt == co::NmtState::operational) {
      for (std::size_t i = 0; i < 4; ++i) {
        if (rpdo[i].valid() && id == (rpdo[i].cob & CAN_SFF_MASK)) {
          if (rpdo[i].type <= 240) {
            rpdo_pending[i] = true;
            rpdo_frame[i] = f;
          } else {
            actuate(rpdo[i], f);
          }
        }
      }
    }
    send_async_tpdos();
  }

  void heartbeat(std::int64_t now) {
    if (heartbeat_ms == 0 || now < next_heartbeat_ns) {
      return;
    }
    send(io::make_can_frame(co::kHeartbeatBase + static_cast<canid_t>(node), {static_cast<std::uint8_t>(nmt)}));
    next_heartbeat_ns = std::max<std::int64_t>(next_heartbeat_ns + std::int64_t{heartbeat_ms} * 1'000'000, now);
  }
};

}  // namespace

struct SimulatedDrives::Impl {
  io::CanSocket bus;
  std::vector<Drive> drives;
  mutable std::mutex mutex;
  std::atomic<bool> stop{false};
  std::thread thread;

  Drive& drive(int node) {
    for (auto& d : drives) {
      if (d.node == node) {
        return d;
      }
    }
    throw std::invalid_argument("simulated drives: no drive at node " + std::to_string(node));
  }

  void run() {
    {
      const std::lock_guard<std::mutex> lock(mutex);
      for (auto& d : drives) {
        d.reset_communication(monotonic_ns());
      }
    }
    while (!stop.load(std::memory_order_acquire)) {
      can_frame f{};
      const int r = bus.receive(f, nullptr, 2'000'000);
      if (r < 0) {
        break;  // the master end closed
      }
      const std::lock_guard<std::mutex> lock(mutex);
      const std::int64_t now = monotonic_ns();
      if (r == 1) {
        for (auto& d : drives) {
          d.handle(f, now);
        }
      }
      for (auto& d : drives) {
        d.heartbeat(now);
      }
      bus.flush();
    }
  }
};

SimulatedDrives::SimulatedDrives(io::CanSocket bus, std::vector<int> nodes, std::uint64_t seed,
                                 const SimDriveOptions& options)
    : nodes_(std::move(nodes)), impl_(std::make_unique<Impl>()) {
  if (nodes_.empty()) {
    throw std::invalid_argument("simulated drives: no node ids");
  }
  impl_->bus = std::move(bus);
  for (const int n : nodes_) {
    if (!co::valid_node(n) || std::count(nodes_.begin(), nodes_.end(), n) != 1) {
      throw std::invalid_argument("simulated drives: node id " + std::to_string(n) + " is outside 1..127 or repeated");
    }
    Drive d;
    d.node = n;
    d.opt = options;
    d.bus = &impl_->bus;
    // An absolute encoder somewhere in +-50 mm (at 1000 counts/mm): home is never zero.
    std::mt19937_64 rng(seed * 1000003u + static_cast<std::uint64_t>(n));
    d.position = static_cast<double>(static_cast<std::int64_t>(rng() % 100'001) - 50'000);
    d.target_od = d.target_actuated = d.actual();
    impl_->drives.push_back(std::move(d));
  }
  impl_->thread = std::thread([this] { impl_->run(); });
}

SimulatedDrives::~SimulatedDrives() {
  impl_->stop.store(true, std::memory_order_release);
  impl_->thread.join();
}

void SimulatedDrives::inject_fault(int node, std::uint64_t after_syncs, std::uint16_t code) {
  const std::lock_guard<std::mutex> lock(impl_->mutex);
  Drive& d = impl_->drive(node);
  d.fault_at = d.syncs + std::max<std::uint64_t>(after_syncs, 1);
  d.fault_code = code;
}

void SimulatedDrives::silence(int node, std::uint64_t after_syncs) {
  const std::lock_guard<std::mutex> lock(impl_->mutex);
  Drive& d = impl_->drive(node);
  if (after_syncs == 0) {
    d.silent = true;
  } else {
    d.silence_at = d.syncs + after_syncs;
  }
}

void SimulatedDrives::refuse(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t code) {
  const std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->drive(node).refused.push_back({index, sub, code});
}

void SimulatedDrives::disable_csp(int node) {
  const std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->drive(node).opt.supports_csp = false;
}

SimDriveSnapshot SimulatedDrives::snapshot(int node) const {
  const std::lock_guard<std::mutex> lock(impl_->mutex);
  const Drive& d = impl_->drive(node);
  SimDriveSnapshot s;
  s.node = d.node;
  s.nmt_state = static_cast<std::uint8_t>(d.nmt);
  s.statusword = d.statusword();
  s.controlword = d.controlword;
  s.mode = d.mode;
  s.position = d.actual();
  s.target = d.target_actuated;
  s.syncs = d.syncs;
  s.heartbeat_ms = d.heartbeat_ms;
  s.controlwords = d.controlwords;
  return s;
}

}  // namespace ts::hal::mock
