// IEEE-1394 CRC-32 of Firewire header and data blocks (poly 0x04C11DB7, MSB first, init and
// xorout 0xFFFFFFFF = CRC-32/BZIP2; check value "123456789" -> 0xFC891918). The host computes it
// on every request; the FPGA sends 0 and the host accepts 0 (dvrk_protocol.md section 1).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace ts::fw {

/// CRC over a byte sequence (in wire order).
[[nodiscard]] std::uint32_t crc32_ieee1394(std::span<const std::uint8_t> bytes) noexcept;

}  // namespace ts::fw
