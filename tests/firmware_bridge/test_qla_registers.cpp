#include <catch2/catch.hpp>

#include "ts/firmware_bridge/qla_registers.hpp"

using namespace ts::fw::qla;

TEST_CASE("Encoder words are 24-bit offset binary with an overflow bit", "[firmware_bridge][qla]") {
  CHECK(encoder::to_counts(0x800000) == 0);
  CHECK(encoder::to_counts(0x800001) == 1);
  CHECK(encoder::to_counts(0x7FFFFF) == -1);
  CHECK(encoder::to_counts(0x000000) == -(1 << 23));
  CHECK(encoder::to_counts(0xFFFFFF) == (1 << 23) - 1);
  // Rev 8 puts A/B/I in bits 28-30 and overflow in bit 24: they never leak into the count.
  CHECK(encoder::to_counts(0x71800005) == 5);
  CHECK(encoder::overflow(0x01800000));
  CHECK_FALSE(encoder::overflow(0x00800000));
  for (const int c : {-(1 << 23), -12345, 0, 1, 98765, (1 << 23) - 1}) {
    const auto p = encoder::preload(c);
    REQUIRE(p.has_value());
    CHECK(encoder::to_counts(*p) == c);
  }
  CHECK_FALSE(encoder::preload(1 << 23).has_value());
  CHECK_FALSE(encoder::preload(-(1 << 23) - 1).has_value());
}

TEST_CASE("Status write words match the dVRK's documented values", "[firmware_bridge][qla]") {
  CHECK(status_write::safety_relay(true) == 0x00030000u);
  CHECK(status_write::safety_relay(false) == 0x00020000u);
  CHECK(status_write::board_power(true) == 0x000C0000u);
  CHECK(status_write::board_power(false) == 0x00080000u);
  CHECK(status_write::amp_enable(0xF, 0xF) == status_write::kAllAmpsOn);
  CHECK(status_write::amp_enable(0xF, 0x0) == status_write::kAllAmpsOff);
  CHECK(status_write::amp_enable(0x5, 0xF) == 0x00000505u);
}

TEST_CASE("Status read fields decode", "[firmware_bridge][qla]") {
  const std::uint32_t s =
      (4u << 28) | (7u << 24) | status::kWatchdogTimeout | status::kBoardPowerEnable | (0x3u << 8) | (0x1u << 4) | 0xFu;
  CHECK(status::axis_count(s) == 4);
  CHECK(status::board_id(s) == 7);
  CHECK((s & status::kWatchdogTimeout) != 0);
  CHECK(status::amps_on(s) == 0x3);
  CHECK(status::safety_trips(s) == 0x1);
  CHECK(status::amps_requested(s) == 0xF);
}

TEST_CASE("DAC quadlets round-trip and addresses are channel|offset", "[firmware_bridge][qla]") {
  const dac::Fields f{true, true, true, dac::ControlMode::current, 0x8123};
  const std::uint32_t q = dac::pack(f);
  CHECK(q == 0xB0008123u);
  const auto u = dac::unpack(q);
  CHECK(u.valid);
  CHECK(u.enable_valid);
  CHECK(u.enable);
  CHECK(u.value == 0x8123);
  CHECK(axis_address(1, AxisReg::dac) == 0x11);
  CHECK(axis_address(4, AxisReg::encoder_position) == 0x45);
  CHECK(board_address(BoardReg::ip_address) == 11);
  CHECK(adc::pot_bits(adc::pack(0x1234, 0xABCD)) == 0x1234);
  CHECK(adc::current_bits(adc::pack(0x1234, 0xABCD)) == 0xABCD);
}

TEST_CASE("Watchdog period converts to 5.2083 us ticks", "[firmware_bridge][qla]") {
  CHECK(watchdog::ticks_from_ns(30'000'000) == 0x1680);  // the firmware default, 30 ms
  CHECK(watchdog::ns_from_ticks(0x1680) == Approx(30'000'000).margin(1));
  CHECK_FALSE(watchdog::ticks_from_ns(0).has_value());
  CHECK_FALSE(watchdog::ticks_from_ns(400'000'000).has_value());  // beyond the 16-bit 341 ms
  CHECK(watchdog::ticks_from_ns(341'000'000).has_value());
}
