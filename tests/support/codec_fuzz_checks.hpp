// The invariants the codec fuzz target checks, shared with the regression test that replays the
// corpus in every build. Returns nullptr when `in` passes, else what failed.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "ts/firmware_bridge/board_emulator.hpp"
#include "ts/firmware_bridge/codec.hpp"

namespace ts::test {

inline const char* check_codec_invariants(fw::BoardEmulator& emulator, std::span<const std::uint8_t> in) {
  const auto req = fw::decode_request(in);
  if (req && !req.value.block.empty() &&
      (req.value.block.data() < in.data() || req.value.block.data() + req.value.block.size() > in.data() + in.size())) {
    return "decoded request block lies outside the datagram";
  }
  if (req && req.value.block.size() != (req.value.tcode == fw::TCode::block_write ? req.value.data_length : 0u)) {
    return "decoded request block size differs from data_length";
  }
  const auto resp = fw::decode_response(in);
  if (resp && resp.value.block.size() != resp.value.data_length) {
    return "decoded response block size differs from data_length";
  }
  std::array<std::uint8_t, fw::kMaxDatagramBytes> reply{};
  const std::size_t n = emulator.handle(in, reply);
  if (n > reply.size()) {
    return "reply larger than the buffer";
  }
  if (n > 0) {
    if (!req) {
      return "the emulator answered a malformed request";
    }
    const auto r = fw::decode_response({reply.data(), n});
    // Replies go back to the request's source id, as the FPGA does; only a host (0xFFD0) source
    // makes them decodable by the host.
    const bool to_host = req.value.src_id == fw::kHostId;
    if (to_host ? !r : r.error != fw::DecodeError::bad_destination) {
      return "the emulator sent a malformed reply";
    }
    if (to_host && r.value.tl != req.value.tl) {
      return "the reply does not echo the transaction label";
    }
  }
  return nullptr;
}

}  // namespace ts::test
