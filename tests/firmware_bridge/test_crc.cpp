#include <catch2/catch.hpp>
#include <cstdint>
#include <string_view>
#include <vector>

#include "ts/firmware_bridge/crc.hpp"

TEST_CASE("IEEE-1394 CRC-32 is CRC-32/BZIP2", "[firmware_bridge][crc]") {
  constexpr std::string_view check = "123456789";
  const std::vector<std::uint8_t> bytes(check.begin(), check.end());
  CHECK(ts::fw::crc32_ieee1394(bytes) == 0xFC891918u);
  CHECK(ts::fw::crc32_ieee1394({}) == 0x00000000u);
  const std::vector<std::uint8_t> one{0x00};
  CHECK(ts::fw::crc32_ieee1394(one) == 0xB1F7404Bu);
}
