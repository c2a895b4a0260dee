// QlaArmIO: hal::ArmIO over the FPGA1394/QLA boards' UDP protocol (fw::Port), as the dVRK
// controller PC drives a Classic PSM: two QLA boards (ids 6 and 7 by default), the dVRK's default
// real-time cycle (each board's block read in turn, one broadcast block write) or sequential
// read/write.
//
// configure(): discovers the boards on the port (IP assignment, hub, nodes), requires every
// configured board id to be there with a QLA1 hardware word and firmware Rev 7-9 (all Rev 7, or all
// Rev 8-9, as broadcast writes need), programs and reads back the watchdog. Errors name the port,
// the board and what was found ("board 7 not found on udp:...: found 6 (QLA1, Rev 8)").
// read(): one block read per board, each waiting at most cycle_timeout / boards; a board whose
// reply is missing, late or malformed is not valid this cycle (Status::error; the arm extrapolates
// and faults after rates::kMaxStaleReads). A board that has not answered for vanish_after_ns is
// gone: Status::deactivate naming it.
// write(): encoder preloads as quadlet writes to the axis' preload register, then the real-time
// block write(s); every write refreshes the boards' watchdog, so a controller that dies leaves the
// amplifiers off within the watchdog period.
// deactivate() / finalize(): amplifiers off and board power off on every board (best effort: a
// board that is gone has its own watchdog).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ts/firmware_bridge/port.hpp"
#include "ts/hal/arm_io.hpp"
#include "ts/hal/clock.hpp"

namespace ts::hal::qla {

struct QlaArmIOOptions {
  fw::PortConfig port;
  fw::Protocol protocol = fw::Protocol::sequential_read_broadcast_write;
  /// The whole read() budget; each board gets its share.
  std::int64_t cycle_timeout_ns = rates::kBoardCycleTimeout_ns;
  /// A board silent this long (host clock) is gone.
  std::int64_t vanish_after_ns = 100'000'000;
};

struct QlaArmIOCounters {
  std::uint64_t reads = 0, writes = 0;
  std::uint64_t stale_reads = 0;  ///< board reads with no valid reply this cycle
  std::uint64_t failed_writes = 0;
};

class QlaArmIO final : public ArmIO {
 public:
  /// `clock` stamps host_receive_ns (the servo loop's clock). Opens the port's socket (throws
  /// io::InputError when it cannot).
  QlaArmIO(QlaArmIOOptions options, const Clock& clock);

  [[nodiscard]] Status configure(const ArmIOConfig& config) override;
  [[nodiscard]] Status activate() override;
  [[nodiscard]] Status deactivate() noexcept override;
  void finalize() noexcept override;
  [[nodiscard]] LifecycleState state() const noexcept override { return life_.state(); }

  [[nodiscard]] Status read(ArmFeedback& out) noexcept override;
  [[nodiscard]] Status write(const ArmCommand& cmd) noexcept override;

  /// Every board the port found at configure() (also those of other arms).
  [[nodiscard]] const std::vector<fw::BoardInfo>& found() const noexcept { return found_; }
  [[nodiscard]] int firmware() const noexcept { return firmware_; }
  [[nodiscard]] fw::Port& port() noexcept { return port_; }
  [[nodiscard]] const QlaArmIOCounters& counters() const noexcept { return counters_; }
  /// The node of config board `index`.
  [[nodiscard]] std::uint8_t node(int index) const { return boards_.at(static_cast<std::size_t>(index)).node; }

 private:
  struct Board {
    std::uint8_t id = 0;
    std::uint8_t node = 0;
    int rank = 0;                    ///< position among the arm's boards by increasing id
    std::int64_t last_reply_ns = 0;  ///< host clock
  };
  void amps_off_and_power_down() noexcept;

  QlaArmIOOptions options_;
  const Clock& clock_;
  fw::Port port_;
  Lifecycle life_;
  std::string arm_name_;
  std::vector<fw::BoardInfo> found_;
  std::vector<Board> boards_;
  int firmware_ = 8;
  std::array<std::uint32_t, 32> quads_{};
  std::array<std::uint32_t, 6 * kMaxBoardsPerArm> write_quads_{};
  QlaArmIOCounters counters_{};
};

}  // namespace ts::hal::qla
