#include "ts/io/crc32.hpp"

#include <array>

namespace ts::io {
namespace {

constexpr std::array<std::uint32_t, 256> make_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i << 24;
    for (int k = 0; k < 8; ++k) {
      c = (c & 0x80000000u) != 0 ? (c << 1) ^ 0x04C11DB7u : c << 1;
    }
    t[i] = c;
  }
  return t;
}
constexpr auto kTable = make_table();

}  // namespace

std::uint32_t crc32_bzip2(std::span<const std::uint8_t> bytes, std::uint32_t crc) noexcept {
  crc ^= 0xFFFFFFFFu;
  for (const std::uint8_t b : bytes) {
    crc = (crc << 8) ^ kTable[((crc >> 24) ^ b) & 0xFFu];
  }
  return crc ^ 0xFFFFFFFFu;
}

}  // namespace ts::io
