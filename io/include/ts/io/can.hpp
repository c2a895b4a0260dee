// SocketCAN transport (raw CAN) and the can-utils candump log format.
//
// CanSocket works on any file descriptor carrying `struct can_frame` records: a real PF_CAN /
// SOCK_RAW / CAN_RAW socket bound to an interface (can0, vcan0), or one end of a
// socketpair(AF_UNIX, SOCK_SEQPACKET) for tests and the simulated drives. Receive filters and
// error-frame filtering are set in the kernel when the fd is a CAN socket and applied in software
// as well (so a socketpair behaves the same). Timestamps come from the kernel (SO_TIMESTAMP) when
// it provides them, else from CLOCK_REALTIME at reception. send() never blocks: when the socket is
// full the frame waits in a bounded queue (kQueueCapacity) that is flushed first on the next
// send()/flush(); when the queue is full too the frame is dropped and counted.
// Opening an interface throws io::InputError naming it and what to do (no AF_CAN in the kernel,
// no such interface, interface down); real-time calls return byte counts / -errno, never throw.
#pragma once

#include <linux/can.h>

#include <array>
#include <cstdint>
#include <cstdio>
#include <initializer_list>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace ts::io {

class CandumpWriter;

/// A classic CAN frame with a standard (or flagged) id and up to 8 data bytes (extra bytes are
/// ignored).
[[nodiscard]] inline can_frame make_can_frame(canid_t id, std::initializer_list<std::uint8_t> data) {
  can_frame f{};
  f.can_id = id;
  std::size_t n = 0;
  for (const std::uint8_t b : data) {
    if (n < CAN_MAX_DLEN) {
      f.data[n++] = b;
    }
  }
  f.can_dlc = static_cast<std::uint8_t>(n);
  return f;
}

class CanSocket {
 public:
  static constexpr std::size_t kQueueCapacity = 256;

  CanSocket() = default;
  ~CanSocket();
  CanSocket(CanSocket&& o) noexcept;
  CanSocket& operator=(CanSocket&& o) noexcept;
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;

  /// A raw CAN socket bound to `iface` (error frames enabled, kernel timestamps on).
  [[nodiscard]] static CanSocket open(const std::string& iface);
  /// Adopts a connected descriptor carrying can_frame records (made non-blocking; closed by us).
  [[nodiscard]] static CanSocket adopt(int fd, std::string name = "socketpair");
  /// Two ends of a local "bus" (socketpair(AF_UNIX, SOCK_SEQPACKET): one record per frame): what one
  /// end sends the other receives, as on a two-node CAN bus. Both ends carry `name`.
  [[nodiscard]] static std::pair<CanSocket, CanSocket> pair(const std::string& name = "sim");

  [[nodiscard]] bool is_open() const noexcept { return fd_ >= 0; }
  [[nodiscard]] int fd() const noexcept { return fd_; }
  [[nodiscard]] const std::string& name() const noexcept { return name_; }

  /// Accept only frames matching one of `filters` (can_filter: id/mask, as CAN_RAW_FILTER).
  /// An empty list accepts everything. Error frames pass when enabled (default on).
  void set_filters(std::span<const can_filter> filters);
  void set_error_frames(bool on);
  /// Records every frame written to the bus and every classic frame received (before the filters,
  /// as candump sees the bus) in `log` (nullptr: off). The writer must outlive its use here.
  void set_log(CandumpWriter* log) noexcept { log_ = log; }

  /// Queues or sends one frame; returns 0 when sent or queued, -ENOBUFS when dropped, -errno on
  /// another error (the link is gone).
  [[nodiscard]] int send(const can_frame& f) noexcept;
  /// Sends what waits in the queue; returns how many are still waiting.
  std::size_t flush() noexcept;
  /// Next accepted frame within timeout_ns: 1 and the frame (+ time in ns since the epoch), 0 on
  /// timeout, -errno on error. Frames not passing the filters are skipped.
  [[nodiscard]] int receive(can_frame& f, std::int64_t* time_ns, std::int64_t timeout_ns) noexcept;

  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_; }
  [[nodiscard]] std::size_t queued() const noexcept { return queue_size_; }

 private:
  [[nodiscard]] bool accepts(const can_frame& f) const noexcept;
  [[nodiscard]] int write_now(const can_frame& f) noexcept;

  int fd_ = -1;
  std::string name_;
  std::vector<can_filter> filters_;
  bool error_frames_ = true;
  std::array<can_frame, kQueueCapacity> queue_{};
  std::size_t queue_head_ = 0, queue_size_ = 0;
  std::uint64_t dropped_ = 0;
  CandumpWriter* log_ = nullptr;
};

/// What an error frame (CAN_ERR_FLAG) reports, in words ("bus-off", "controller: rx error
/// passive", ...).
[[nodiscard]] std::string describe_error_frame(const can_frame& f);

// --- candump log format: "(1700000000.123456) can0 123#DEADBEEF" ---------------------------------
// Standard ids print as 3 hex digits, extended ids as 8 (CAN_EFF_FLAG not printed), error frames as
// 8 digits including CAN_ERR_FLAG; remote frames as "123#R" (with an optional length digit).

struct CandumpRecord {
  std::int64_t time_ns = 0;
  std::string iface;
  can_frame frame{};
};

[[nodiscard]] std::string format_candump(const CandumpRecord& r);
/// Parses one line; throws io::InputError naming `where` (file:line) and what is wrong.
[[nodiscard]] CandumpRecord parse_candump(const std::string& line, const std::string& where = "candump line");

/// Appends records to a log file, one line each, flushed per line (nothing lost on a fault).
class CandumpWriter {
 public:
  explicit CandumpWriter(const std::string& path);
  ~CandumpWriter();
  CandumpWriter(const CandumpWriter&) = delete;
  CandumpWriter& operator=(const CandumpWriter&) = delete;
  void write(const CandumpRecord& r);
  /// The real-time form: formats into a stack buffer, never throws; a failed write is counted.
  void log(std::int64_t time_ns, const std::string& iface, const can_frame& f) noexcept;
  [[nodiscard]] std::uint64_t failed_writes() const noexcept { return failed_; }

 private:
  std::FILE* f_ = nullptr;
  std::string path_;
  std::uint64_t failed_ = 0;
};

/// Reads a whole log; throws io::InputError at the first malformed line (file:line).
[[nodiscard]] std::vector<CandumpRecord> read_candump(const std::string& path);

}  // namespace ts::io
