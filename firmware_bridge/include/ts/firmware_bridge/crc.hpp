// IEEE-1394 CRC-32 of Firewire header and data blocks: CRC-32/BZIP2 (io/crc32.hpp). The host
// computes it on every request; the FPGA sends 0 and the host accepts 0 (dvrk_protocol.md section 1).
#pragma once

#include <cstdint>
#include <span>

#include "ts/io/crc32.hpp"

namespace ts::fw {

/// CRC over a byte sequence (in wire order).
[[nodiscard]] inline std::uint32_t crc32_ieee1394(std::span<const std::uint8_t> bytes) noexcept {
  return io::crc32_bzip2(bytes);
}

}  // namespace ts::fw
