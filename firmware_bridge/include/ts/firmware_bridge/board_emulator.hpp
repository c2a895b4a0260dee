// BoardEmulator: N FPGA1394/QLA boards answering the dVRK Ethernet protocol on UDP, in front of a
// Plant (dvrk_protocol.md sections 1-5 and 9).
//
// Modes (by firmware): Rev 8 = Ethernet/Firewire bridge (one UDP endpoint, Firewire node numbers
// 0..N-1 in the configured board order, the first board is the hub); Rev 9 = Ethernet-only
// addressing (node = board id, NOFORWARD echoed in the trailer). Rev 7 boards use the 5-quadlet
// write block and find their slice of a broadcast write by rank.
// Served: discovery (IP assignment broadcast to reg 11, version registers 4/7/12, broadcast
// quadlet reads answered by the hub), quadlet and block reads and writes, broadcast writes of the
// real-time block. Not served (counted as unsupported, answered with zeros): PROM, Dallas, data
// collection and waveform spaces, the broadcast-query hub block (protocol bqrw); Rev 9's per-board
// IP addresses and multicast group (all boards answer on the one bound address).
//
// Time: real time (the plant advances with CLOCK_MONOTONIC), or lockstep: the emulator's clock and
// the plant advance by exactly one servo period per write cycle (a real-time block write that
// reaches the last board in bus order, unicast or broadcast), so a run over the wire is
// deterministic.
// Simulation side channel (port.hpp): block reads and writes with address bits 47-32 = kSimSpace
// read the plant's ground truth and place it; real boards have no such space.
// Faults (seeded): request loss, reply delay, duplication, corruption (truncated reply or a header
// bit flipped), and silent boards (neither answer nor apply writes).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "ts/core/rates.hpp"
#include "ts/firmware_bridge/codec.hpp"
#include "ts/firmware_bridge/plant.hpp"
#include "ts/firmware_bridge/qla_board.hpp"
#include "ts/io/udp.hpp"

namespace ts::fw {

struct FaultConfig {
  double loss = 0.0;          ///< probability that a request is lost (no effect, no reply)
  double duplicate = 0.0;     ///< probability that a reply is sent twice
  double corrupt = 0.0;       ///< probability that a reply is truncated or has a header bit flipped
  std::int64_t delay_ns = 0;  ///< every reply leaves this much later
  std::vector<std::uint8_t> silent_boards;
  std::uint64_t seed = 1;
};

/// Parses "loss=0.05,delay_us=200,dup=0.01,corrupt=0.01,silent=7,seed=3" (any subset, any order;
/// silent takes board ids joined by ':'). Throws io::InputError naming the bad key or value.
[[nodiscard]] FaultConfig parse_fault_spec(const std::string& spec);

/// The dVRK's board ids of PSM1 (boards A and B).
[[nodiscard]] inline std::vector<std::uint8_t> default_psm_boards() {
  std::vector<std::uint8_t> ids(2);
  ids[0] = 6;
  ids[1] = 7;
  return ids;
}

struct EmulatorConfig {
  io::Endpoint bind{0x7F000001, kUdpPort};
  std::vector<std::uint8_t> boards = default_psm_boards();
  int firmware = 8;
  bool lockstep = false;
  std::int64_t lockstep_period_ns = rates::kServo.period_ns;
  bool listen_broadcast = true;  ///< also receive the discovery broadcasts of bind's network
  FaultConfig faults;
};

struct EmulatorStats {
  std::uint64_t received = 0;
  std::uint64_t replies = 0;
  std::uint64_t reads = 0;
  std::uint64_t writes = 0;
  std::uint64_t broadcasts = 0;
  std::uint64_t cycles = 0;
  std::uint64_t unknown_node = 0;
  std::uint64_t unsupported = 0;
  std::uint64_t lost = 0;
  std::uint64_t delayed = 0;
  std::uint64_t duplicated = 0;
  std::uint64_t corrupted = 0;
  std::uint64_t silenced = 0;
  std::uint64_t sim_requests = 0;  ///< side-channel requests (simulation only, port.hpp)
  /// Real time: the longest interval between two passes of the serving loop (ns), and how many
  /// exceeded 5 ms. A pass waits at most 1 ms for a datagram, so a longer interval means the
  /// emulator's process was kept off the CPU. The boards' time ran on meanwhile, but commands the
  /// emulator had not read yet took effect late: to the arm this looks like a stalled host.
  std::int64_t longest_pass_gap_ns = 0;
  std::uint64_t pass_gaps_over_5ms = 0;
  DecodeStats decode;
};

class BoardEmulator {
 public:
  /// Validates the configuration (board ids 0..15, distinct, at most 16; firmware 7..9; fault
  /// probabilities in [0, 1]); throws io::InputError naming the bad value.
  BoardEmulator(EmulatorConfig config, Plant& plant);
  ~BoardEmulator();
  BoardEmulator(const BoardEmulator&) = delete;
  BoardEmulator& operator=(const BoardEmulator&) = delete;

  /// Protocol only, no sockets, no faults: handles one request datagram at the emulator's current
  /// time and writes the reply (if any) into `reply`; returns its size (0 = no reply).
  std::size_t handle(std::span<const std::uint8_t> datagram, std::span<std::uint8_t> reply);
  /// Advances the emulator clock, the boards' timing and the plant to now_ns.
  void advance_to(std::int64_t now_ns);
  [[nodiscard]] std::int64_t now_ns() const noexcept { return now_ns_; }

  /// Binds the unicast socket (and the broadcast one); throws io::InputError (address in use, ...).
  void open();
  [[nodiscard]] io::Endpoint local() const noexcept;
  /// Serves until `stop` becomes true (polling it at least every millisecond).
  void serve(const std::atomic<bool>& stop);

  [[nodiscard]] const EmulatorStats& stats() const noexcept { return stats_; }
  [[nodiscard]] const QlaBoard& board(std::uint8_t id) const;
  /// One line: traffic, rejections by reason, faults, board events.
  [[nodiscard]] std::string summary() const;

 private:
  struct Pending;
  [[nodiscard]] QlaBoard* board_for_node(std::uint8_t node, int* rank, std::uint8_t* reply_node);
  [[nodiscard]] bool silent(std::uint8_t board_id) const noexcept;
  [[nodiscard]] int rank_of(std::uint8_t board_id) const noexcept;
  void complete_cycle();
  std::size_t handle_sim(const Request& req, std::span<std::uint8_t> reply, const Trailer& trailer);
  void send_reply(const io::Endpoint& to, std::span<const std::uint8_t> bytes);
  void flush_due(std::int64_t wall_ns);

  EmulatorConfig config_;
  Plant& plant_;
  std::vector<QlaBoard> boards_;  ///< bus order = config order
  std::int64_t now_ns_ = 0;
  EmulatorStats stats_{};
  std::mt19937_64 rng_;
  io::UdpSocket unicast_;
  io::UdpSocket broadcast_;
  std::vector<Pending> pending_;
  std::vector<std::uint32_t> quads_;  ///< scratch, sized once
};

}  // namespace ts::fw
