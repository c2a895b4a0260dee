// CANopen (CiA 301) and CiA 402 message formats: the pure encode/decode layer under the motion
// platform's CANopen master (hal/canopen). No I/O here: frames in, frames out.
//
// COB-IDs (pre-defined connection set, node 1..127): NMT 0x000, SYNC 0x080, EMCY 0x080 + node,
// TPDOn 0x180/0x280/0x380/0x480 + node, RPDOn 0x200/0x300/0x400/0x500 + node, SDO server -> client
// 0x580 + node, client -> server 0x600 + node, heartbeat 0x700 + node. Multi-byte values are little
// endian.
#pragma once

#include <linux/can.h>

#include <cstdint>
#include <optional>
#include <string>

namespace ts::io::canopen {

inline constexpr canid_t kNmt = 0x000, kSync = 0x080, kEmcyBase = 0x080, kSdoTxBase = 0x580, kSdoRxBase = 0x600,
                         kHeartbeatBase = 0x700;
[[nodiscard]] constexpr canid_t tpdo(int n, int node) { return static_cast<canid_t>(0x180 + 0x100 * (n - 1) + node); }
[[nodiscard]] constexpr canid_t rpdo(int n, int node) { return static_cast<canid_t>(0x200 + 0x100 * (n - 1) + node); }
[[nodiscard]] constexpr bool valid_node(int node) { return node >= 1 && node <= 127; }

// --- NMT and heartbeat ---------------------------------------------------------------------------
enum class NmtCommand : std::uint8_t {
  start = 0x01,
  stop = 0x02,
  pre_operational = 0x80,
  reset_node = 0x81,
  reset_communication = 0x82
};
/// node 0 addresses every node.
[[nodiscard]] can_frame nmt(NmtCommand cmd, int node);
[[nodiscard]] can_frame sync_frame();

enum class NmtState : std::uint8_t { boot_up = 0x00, stopped = 0x04, operational = 0x05, pre_operational = 0x7F };
struct Heartbeat {
  int node = 0;
  NmtState state = NmtState::boot_up;
};
/// A heartbeat (or boot-up) frame, or nullopt for any other frame or an unknown state byte.
[[nodiscard]] std::optional<Heartbeat> parse_heartbeat(const can_frame& f);
[[nodiscard]] std::string to_string(NmtState s);

// --- EMCY ------------------------------------------------------------------------------------------
struct Emcy {
  int node = 0;
  std::uint16_t code = 0;  ///< 0x0000 = error reset / no error
  std::uint8_t error_register = 0;
  std::uint8_t vendor[5] = {};
};
[[nodiscard]] std::optional<Emcy> parse_emcy(const can_frame& f);
/// The CiA 301/402 meaning of an emergency error code ("following error", "overcurrent", ...).
[[nodiscard]] std::string describe_emcy(std::uint16_t code);

// --- SDO -------------------------------------------------------------------------------------------
/// Expedited download (write) of 1..4 bytes to index:subindex.
[[nodiscard]] can_frame sdo_download_expedited(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                               int bytes);
/// Segmented download initiate with the total size.
[[nodiscard]] can_frame sdo_download_initiate(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t size);
/// Download segment: up to 7 bytes, toggle bit, last-segment flag.
[[nodiscard]] can_frame sdo_download_segment(int node, const std::uint8_t* data, int n, bool toggle, bool last);
[[nodiscard]] can_frame sdo_upload_initiate(int node, std::uint16_t index, std::uint8_t sub);
[[nodiscard]] can_frame sdo_upload_segment_request(int node, bool toggle);
[[nodiscard]] can_frame sdo_abort(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t code,
                                  bool from_server);

/// A server (drive) response, classified by its command specifier.
struct SdoResponse {
  enum class Kind : std::uint8_t {
    download_ack,          ///< initiate download confirmed (0x60)
    download_segment_ack,  ///< segment confirmed (0x20 | toggle)
    upload_expedited,      ///< value and size in `value`, `size`
    upload_segmented,      ///< initiate upload, segmented: total `size` (0 if not indicated)
    upload_segment,        ///< `data[0..size)`, `last`, `toggle`
    abort                  ///< `abort_code`
  } kind = Kind::abort;
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint32_t value = 0;
  std::uint32_t size = 0;
  std::uint8_t data[7] = {};
  bool toggle = false;
  bool last = false;
  std::uint32_t abort_code = 0;
};
/// Parses a frame from `node`'s SDO server; nullopt when it is not one, or is malformed.
[[nodiscard]] std::optional<SdoResponse> parse_sdo_response(const can_frame& f, int node);
/// The CiA 301 text of an abort code ("SDO protocol timed out", "Object does not exist ...").
[[nodiscard]] std::string describe_sdo_abort(std::uint32_t code);
inline constexpr std::uint32_t kAbortTimeout = 0x05040000, kAbortToggle = 0x05030000, kAbortNoObject = 0x06020000,
                               kAbortGeneral = 0x08000000, kAbortReadOnly = 0x06010002, kAbortWriteOnly = 0x06010001,
                               kAbortNoSubindex = 0x06090011, kAbortValueRange = 0x06090030,
                               kAbortNotMappable = 0x06040041, kAbortPdoLength = 0x06040042, kAbortLength = 0x06070010,
                               kAbortDeviceState = 0x08000022, kAbortUnknownCommand = 0x05040001;

// --- Communication objects (CiA 301) and PDOs --------------------------------------------------------
inline constexpr std::uint16_t kDeviceType = 0x1000, kErrorRegister = 0x1001, kDeviceName = 0x1008,
                               kHeartbeatProducer = 0x1017;
/// Communication (COB-ID in :01, transmission type in :02) and mapping (count in :00, entries
/// in :01..) parameters of PDO n (1..4).
[[nodiscard]] constexpr std::uint16_t rpdo_communication(int n) { return static_cast<std::uint16_t>(0x1400 + n - 1); }
[[nodiscard]] constexpr std::uint16_t rpdo_mapping(int n) { return static_cast<std::uint16_t>(0x1600 + n - 1); }
[[nodiscard]] constexpr std::uint16_t tpdo_communication(int n) { return static_cast<std::uint16_t>(0x1800 + n - 1); }
[[nodiscard]] constexpr std::uint16_t tpdo_mapping(int n) { return static_cast<std::uint16_t>(0x1A00 + n - 1); }
/// Bit 31 of a PDO COB-ID: the PDO is not valid (disabled).
inline constexpr std::uint32_t kPdoInvalid = 0x80000000u;
/// Transmission type 1: synchronous, every SYNC (RPDO: actuated at the next SYNC).
inline constexpr std::uint8_t kTransmitEverySync = 1, kTransmitAsync = 255;
/// A mapping entry: index, sub-index and length in bits, as written to 0x1600:n / 0x1A00:n.
[[nodiscard]] constexpr std::uint32_t mapping_entry(std::uint16_t index, std::uint8_t sub, std::uint8_t bits) {
  return static_cast<std::uint32_t>(index) << 16 | static_cast<std::uint32_t>(sub) << 8 | bits;
}
/// CiA 402 device type in 0x1000 bits 0-15.
inline constexpr std::uint32_t kProfileCia402 = 402;

// --- CiA 402 drive profile -------------------------------------------------------------------------
inline constexpr std::uint16_t kErrorCode = 0x603F, kControlword = 0x6040, kStatusword = 0x6041,
                               kModesOfOperation = 0x6060, kModesDisplay = 0x6061, kPositionActual = 0x6064,
                               kFollowingErrorWindow = 0x6065, kTargetPosition = 0x607A, kProfileVelocity = 0x6081,
                               kProfileAcceleration = 0x6083, kInterpolationPeriod = 0x60C2,
                               kFollowingErrorActual = 0x60F4, kSupportedModes = 0x6502;
/// 0x6502 bits: profile position (bit 0), cyclic synchronous position (bit 7).
inline constexpr std::uint32_t kSupportsPp = 1u << 0, kSupportsCsp = 1u << 7;
namespace statusword {
inline constexpr std::uint16_t kFault = 1u << 3, kVoltageEnabled = 1u << 4, kWarning = 1u << 7, kRemote = 1u << 9,
                               kTargetReached = 1u << 10, kSetpointAck = 1u << 12, kFollowingError = 1u << 13;
}  // namespace statusword
enum class Mode : std::int8_t { profile_position = 1, cyclic_synchronous_position = 8 };
namespace controlword {
inline constexpr std::uint16_t kDisableVoltage = 0x0000, kQuickStop = 0x0002, kShutdown = 0x0006, kSwitchOn = 0x0007,
                               kEnableOperation = 0x000F, kFaultReset = 0x0080;
/// Profile position: bit 4 new set-point (rising edge), bit 5 change set immediately.
inline constexpr std::uint16_t kNewSetpoint = 1u << 4, kChangeImmediately = 1u << 5;
}  // namespace controlword
enum class DriveState : std::uint8_t {
  not_ready_to_switch_on,
  switch_on_disabled,
  ready_to_switch_on,
  switched_on,
  operation_enabled,
  quick_stop_active,
  fault_reaction_active,
  fault
};
/// The power state from a statusword (CiA 402 masks 0x4F / 0x6F).
[[nodiscard]] DriveState drive_state(std::uint16_t statusword);
[[nodiscard]] std::string to_string(DriveState s);
/// The controlword that moves a drive one step from `s` towards operation enabled (fault -> fault
/// reset, ...); nullopt once enabled or while a fault reaction is running.
[[nodiscard]] std::optional<std::uint16_t> next_controlword_towards_enabled(DriveState s);

}  // namespace ts::io::canopen
