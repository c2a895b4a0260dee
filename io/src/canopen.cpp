#include "ts/io/canopen.hpp"

#include "ts/io/can.hpp"

#include <cstring>

namespace ts::io::canopen {
namespace {

can_frame sdo8(int node, std::uint8_t cmd, std::uint16_t index, std::uint8_t sub, std::uint32_t value) {
  return make_can_frame(kSdoRxBase + static_cast<canid_t>(node),
                        {cmd, static_cast<std::uint8_t>(index), static_cast<std::uint8_t>(index >> 8), sub,
                         static_cast<std::uint8_t>(value), static_cast<std::uint8_t>(value >> 8),
                         static_cast<std::uint8_t>(value >> 16), static_cast<std::uint8_t>(value >> 24)});
}

std::uint32_t le32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

}  // namespace

can_frame nmt(NmtCommand cmd, int node) {
  return make_can_frame(kNmt, {static_cast<std::uint8_t>(cmd), static_cast<std::uint8_t>(node)});
}
can_frame sync_frame() { return make_can_frame(kSync, {}); }

std::optional<Heartbeat> parse_heartbeat(const can_frame& f) {
  const canid_t id = f.can_id & CAN_SFF_MASK;
  if ((f.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0 || id <= kHeartbeatBase ||
      id > kHeartbeatBase + 127 || f.can_dlc != 1) {
    return std::nullopt;
  }
  const std::uint8_t s = f.data[0] & 0x7F;  // bit 7 is the node-guarding toggle
  if (s != 0x00 && s != 0x04 && s != 0x05 && s != 0x7F) {
    return std::nullopt;
  }
  return Heartbeat{static_cast<int>(id - kHeartbeatBase), static_cast<NmtState>(s)};
}

std::string to_string(NmtState s) {
  switch (s) {
    case NmtState::boot_up:
      return "boot-up";
    case NmtState::stopped:
      return "stopped";
    case NmtState::operational:
      return "operational";
    case NmtState::pre_operational:
      return "pre-operational";
  }
  return "unknown";
}

std::optional<Emcy> parse_emcy(const can_frame& f) {
  const canid_t id = f.can_id & CAN_SFF_MASK;
  if ((f.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0 || id <= kEmcyBase || id > kEmcyBase + 127 ||
      f.can_dlc != 8) {
    return std::nullopt;
  }
  Emcy e;
  e.node = static_cast<int>(id - kEmcyBase);
  e.code = static_cast<std::uint16_t>(f.data[0] | f.data[1] << 8);
  e.error_register = f.data[2];
  std::memcpy(e.vendor, f.data + 3, 5);
  return e;
}

std::string describe_emcy(std::uint16_t code) {
  struct Entry {
    std::uint16_t code, mask;
    const char* text;
  };
  static constexpr Entry kTable[] = {
      {0x0000, 0xFFFF, "error reset / no error"},
      {0x8611, 0xFFFF, "following error"},
      {0x8130, 0xFFFF, "life guard or heartbeat error"},
      {0x8110, 0xFFFF, "CAN overrun"},
      {0x8120, 0xFFFF, "CAN in error passive mode"},
      {0x8140, 0xFFFF, "recovered from bus-off"},
      {0x2300, 0xFF00, "output current (overcurrent)"},
      {0x3200, 0xFF00, "DC link voltage"},
      {0x4200, 0xFF00, "device temperature"},
      {0x4300, 0xFF00, "drive temperature"},
      {0x5000, 0xF000, "device hardware"},
      {0x6000, 0xF000, "device software"},
      {0x7300, 0xFF00, "sensor (encoder)"},
      {0x8000, 0xF000, "monitoring"},
      {0x1000, 0xF000, "generic error"},
      {0xFF00, 0xFF00, "manufacturer specific"},
  };
  for (const auto& e : kTable) {
    if ((code & e.mask) == e.code) {
      return e.text;
    }
  }
  return "unlisted error code";
}

can_frame sdo_download_expedited(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t value, int bytes) {
  const int n = bytes < 1 ? 1 : bytes > 4 ? 4 : bytes;
  const auto cmd = static_cast<std::uint8_t>(0x23 | (4 - n) << 2);  // e = 1, s = 1, n = unused bytes
  return sdo8(node, cmd, index, sub, n == 4 ? value : value & ((1u << (8 * n)) - 1u));
}
can_frame sdo_download_initiate(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t size) {
  return sdo8(node, 0x21, index, sub, size);
}
can_frame sdo_download_segment(int node, const std::uint8_t* data, int n, bool toggle, bool last) {
  const int k = n < 0 ? 0 : n > 7 ? 7 : n;
  can_frame f{};
  f.can_id = kSdoRxBase + static_cast<canid_t>(node);
  f.can_dlc = 8;
  f.data[0] = static_cast<std::uint8_t>((toggle ? 0x10 : 0) | (7 - k) << 1 | (last ? 1 : 0));
  std::memcpy(f.data + 1, data, static_cast<std::size_t>(k));
  return f;
}
can_frame sdo_upload_initiate(int node, std::uint16_t index, std::uint8_t sub) {
  return sdo8(node, 0x40, index, sub, 0);
}
can_frame sdo_upload_segment_request(int node, bool toggle) {
  can_frame f = sdo8(node, static_cast<std::uint8_t>(0x60 | (toggle ? 0x10 : 0)), 0, 0, 0);
  return f;
}
can_frame sdo_abort(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t code, bool from_server) {
  can_frame f = sdo8(node, 0x80, index, sub, code);
  f.can_id = (from_server ? kSdoTxBase : kSdoRxBase) + static_cast<canid_t>(node);
  return f;
}

std::optional<SdoResponse> parse_sdo_response(const can_frame& f, int node) {
  if ((f.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0 ||
      (f.can_id & CAN_SFF_MASK) != kSdoTxBase + static_cast<canid_t>(node) || f.can_dlc != 8) {
    return std::nullopt;
  }
  SdoResponse r;
  const std::uint8_t cmd = f.data[0];
  r.index = static_cast<std::uint16_t>(f.data[1] | f.data[2] << 8);
  r.sub = f.data[3];
  switch (cmd >> 5) {
    case 3:  // initiate download response
      r.kind = SdoResponse::Kind::download_ack;
      return r;
    case 1:  // download segment response
      r.kind = SdoResponse::Kind::download_segment_ack;
      r.toggle = (cmd & 0x10) != 0;
      return r;
    case 2:  // initiate upload response
      if ((cmd & 0x02) != 0) {
        r.kind = SdoResponse::Kind::upload_expedited;
        r.size = (cmd & 0x01) != 0 ? 4u - ((cmd >> 2) & 3u) : 4u;
        r.value = le32(f.data + 4) & (r.size == 4 ? 0xFFFFFFFFu : (1u << (8 * r.size)) - 1u);
      } else {
        r.kind = SdoResponse::Kind::upload_segmented;
        r.size = (cmd & 0x01) != 0 ? le32(f.data + 4) : 0;
      }
      return r;
    case 0: {  // upload segment response
      r.kind = SdoResponse::Kind::upload_segment;
      r.toggle = (cmd & 0x10) != 0;
      r.last = (cmd & 0x01) != 0;
      r.size = 7u - ((cmd >> 1) & 7u);
      std::memcpy(r.data, f.data + 1, 7);
      r.index = 0;
      r.sub = 0;
      return r;
    }
    case 4:  // abort
      r.kind = SdoResponse::Kind::abort;
      r.abort_code = le32(f.data + 4);
      return r;
    default:
      return std::nullopt;
  }
}

std::string describe_sdo_abort(std::uint32_t code) {
  switch (code) {
    case 0x05030000:
      return "toggle bit not alternated";
    case 0x05040000:
      return "SDO protocol timed out";
    case 0x05040001:
      return "client/server command specifier not valid or unknown";
    case 0x06010000:
      return "unsupported access to an object";
    case 0x06010001:
      return "attempt to read a write-only object";
    case 0x06010002:
      return "attempt to write a read-only object";
    case 0x06020000:
      return "object does not exist in the object dictionary";
    case 0x06040041:
      return "object cannot be mapped to the PDO";
    case 0x06040042:
      return "the number and length of the objects to be mapped would exceed the PDO length";
    case 0x06070010:
      return "data type does not match, length of service parameter does not match";
    case 0x06090011:
      return "sub-index does not exist";
    case 0x06090030:
      return "invalid value for parameter";
    case 0x08000000:
      return "general error";
    case 0x08000020:
      return "data cannot be transferred or stored to the application";
    case 0x08000022:
      return "data cannot be transferred because of the present device state";
    default:
      return "unlisted abort code";
  }
}

DriveState drive_state(std::uint16_t sw) {
  if ((sw & 0x4F) == 0x00) {
    return DriveState::not_ready_to_switch_on;
  }
  if ((sw & 0x4F) == 0x40) {
    return DriveState::switch_on_disabled;
  }
  if ((sw & 0x6F) == 0x21) {
    return DriveState::ready_to_switch_on;
  }
  if ((sw & 0x6F) == 0x23) {
    return DriveState::switched_on;
  }
  if ((sw & 0x6F) == 0x27) {
    return DriveState::operation_enabled;
  }
  if ((sw & 0x6F) == 0x07) {
    return DriveState::quick_stop_active;
  }
  if ((sw & 0x4F) == 0x0F) {
    return DriveState::fault_reaction_active;
  }
  if ((sw & 0x4F) == 0x08) {
    return DriveState::fault;
  }
  return DriveState::not_ready_to_switch_on;
}

std::string to_string(DriveState s) {
  static constexpr const char* kNames[] = {
      "not ready to switch on", "switch on disabled", "ready to switch on",    "switched on",
      "operation enabled",      "quick stop active",  "fault reaction active", "fault"};
  return kNames[static_cast<int>(s)];
}

std::optional<std::uint16_t> next_controlword_towards_enabled(DriveState s) {
  switch (s) {
    case DriveState::fault:
      return controlword::kFaultReset;
    case DriveState::switch_on_disabled:
      return controlword::kShutdown;
    case DriveState::quick_stop_active:
      return controlword::kDisableVoltage;  // back to switch on disabled, then up again
    case DriveState::ready_to_switch_on:
      return controlword::kSwitchOn;
    case DriveState::switched_on:
      return controlword::kEnableOperation;
    case DriveState::not_ready_to_switch_on:
    case DriveState::operation_enabled:
    case DriveState::fault_reaction_active:
      return std::nullopt;
  }
  return std::nullopt;
}

}  // namespace ts::io::canopen
