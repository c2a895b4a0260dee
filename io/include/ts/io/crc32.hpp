// CRC-32 (poly 0x04C11DB7, MSB first, init and xorout 0xFFFFFFFF = CRC-32/BZIP2; check value
// "123456789" -> 0xFC891918). The IEEE-1394 CRC of the FPGA1394 packets (firmware_bridge) and the
// chunk check of the recording files (io/recording) are this one function.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace ts::io {

/// CRC over a byte sequence (in stream order). `crc` continues a previous call's result.
[[nodiscard]] std::uint32_t crc32_bzip2(std::span<const std::uint8_t> bytes, std::uint32_t crc = 0) noexcept;

}  // namespace ts::io
