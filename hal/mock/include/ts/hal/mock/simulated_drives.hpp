// Simulated CiA 402 servo drives on a CAN bus: the motion platform of the bench world, answering
// on one end of a local bus (io::CanSocket::pair) exactly as real drives answer on can0.
//
// Each drive is a CANopen slave with an object dictionary, an SDO server (expedited; segmented
// upload of the device name), NMT (boot-up message on start and after a reset, pre-operational /
// operational / stopped), a heartbeat producer (0x1017, ms), four RPDOs and four TPDOs whose
// mappings are configured through 0x1600.. / 0x1A00.. with the CiA 301 rules (disable the PDO,
// zero the count, write the entries, set the count, enable), synchronous transmission (RPDO data
// is actuated at the next SYNC, TPDOs sample at each SYNC), EMCY on faults, and the CiA 402 power
// state machine (controlword 0x6040 / statusword 0x6041).
//
// Motion: position in encoder counts (0x6064), started at a seeded absolute position. Cyclic
// synchronous position (mode 8): at each SYNC the axis moves towards the target actuated at the
// previous SYNC, at most `max_velocity` counts/s for one interpolation period (0x60C2), so a
// reachable target is met exactly and the position reported at SYNC k is the target of SYNC k-1.
// Profile position (mode 1): a set-point is taken on the rising edge of controlword bit 4 and
// approached at the profile velocity (0x6081). A following error beyond 0x6065 faults the drive
// (EMCY 0x8611).
//
// Faults are injected by the bench (a drive fault at a given SYNC, a drive that goes silent, an
// object whose SDO access is refused with a given abort code, a drive without CSP) so the master's
// reactions can be tested. The drives run on their own thread, like real drives, and use the
// machine's monotonic clock for heartbeats.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ts/io/can.hpp"

namespace ts::hal::mock {

struct SimDriveOptions {
  double max_velocity_counts_s = 100'000.0;  ///< 100 mm/s at 1000 counts/mm
  bool supports_csp = true;
  std::string name = "tissue-scan simulated CiA 402 drive";
};

/// What a drive looks like from outside, for tests and the bench report.
struct SimDriveSnapshot {
  int node = 0;
  std::uint8_t nmt_state = 0;  ///< io::canopen::NmtState value
  std::uint16_t statusword = 0;
  std::uint16_t controlword = 0;
  std::int8_t mode = 0;
  std::int32_t position = 0;  ///< counts
  std::int32_t target = 0;    ///< counts, as actuated
  std::uint64_t syncs = 0;    ///< SYNCs seen while operational
  std::uint16_t heartbeat_ms = 0;
  std::vector<std::uint16_t> controlwords;  ///< every controlword value received, in order
};

class SimulatedDrives {
 public:
  /// Drives at `nodes` (1..127, distinct) on `bus`; they boot (boot-up message) when the thread
  /// starts, which the constructor does.
  SimulatedDrives(io::CanSocket bus, std::vector<int> nodes, std::uint64_t seed, const SimDriveOptions& options = {});
  ~SimulatedDrives();
  SimulatedDrives(const SimulatedDrives&) = delete;
  SimulatedDrives& operator=(const SimulatedDrives&) = delete;

  /// Node `node` enters Fault at its `after_syncs`-th SYNC while operational, sending EMCY `code`.
  void inject_fault(int node, std::uint64_t after_syncs, std::uint16_t code = 0x2310);
  /// Node `node` stops answering anything (no SDO, PDO or heartbeat) at its `after_syncs`-th SYNC
  /// while operational (0: at once, as a drive that was never powered).
  void silence(int node, std::uint64_t after_syncs = 0);
  /// SDO access to index:sub of node `node` is aborted with `code` (0: not answered at all, so the
  /// client times out).
  void refuse(int node, std::uint16_t index, std::uint8_t sub, std::uint32_t code);
  /// Node `node` supports profile position only.
  void disable_csp(int node);

  [[nodiscard]] SimDriveSnapshot snapshot(int node) const;
  [[nodiscard]] const std::vector<int>& nodes() const noexcept { return nodes_; }

  struct Impl;

 private:
  std::vector<int> nodes_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ts::hal::mock
