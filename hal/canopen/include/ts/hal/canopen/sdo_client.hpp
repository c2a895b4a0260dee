// SDO client (CiA 301) over a CAN socket: confirmed reads and writes of one node's object
// dictionary, expedited (<= 4 bytes) and segmented, with a timeout per exchange.
//
// Every call is a blocking transaction for configuration and bring-up (not for the cyclic path,
// which uses PDOs). Outcomes come back as a Status naming the node, the object and the reason: the
// server's abort code and its CiA 301 text, or a timeout (after which the client sends the abort
// 0x05040000 to the server, as the standard asks). Frames from other nodes or other services are
// ignored while waiting.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "ts/core/rates.hpp"
#include "ts/core/status.hpp"
#include "ts/io/can.hpp"
#include "ts/io/canopen.hpp"

namespace ts::hal::canopen {

class SdoClient {
 public:
  SdoClient(io::CanSocket& bus, int node, std::int64_t timeout_ns = rates::kSdoTimeout_ns);

  /// Writes `bytes` (1..4) of `value` to index:sub (expedited download).
  [[nodiscard]] Status write(std::uint16_t index, std::uint8_t sub, std::uint32_t value, int bytes);
  /// Writes any number of bytes (expedited up to 4, segmented above).
  [[nodiscard]] Status write_bytes(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data);
  /// Reads index:sub (expedited or segmented) into `out`.
  [[nodiscard]] Status read(std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out);
  /// Reads an unsigned value of up to 4 bytes.
  [[nodiscard]] Status read_u32(std::uint16_t index, std::uint8_t sub, std::uint32_t& value);

  /// The abort code of the last failed transaction (0 if none; 0x05040000 for a timeout).
  [[nodiscard]] std::uint32_t last_abort() const noexcept { return last_abort_; }
  [[nodiscard]] int node() const noexcept { return node_; }
  /// Frames that arrive while waiting and are not this node's SDO answers (heartbeats, EMCY,
  /// PDOs) go to `handler` instead of being dropped.
  void set_other_frames(std::function<void(const can_frame&)> handler) { other_ = std::move(handler); }

 private:
  enum class Wait { ok, aborted, timeout, io_error };
  Wait await(io::canopen::SdoResponse& r);
  Status fail(const char* what, std::uint16_t index, std::uint8_t sub, Wait w, const io::canopen::SdoResponse& r);

  io::CanSocket& bus_;
  int node_;
  std::int64_t timeout_ns_;
  std::uint32_t last_abort_ = 0;
  std::function<void(const can_frame&)> other_;
};

}  // namespace ts::hal::canopen
