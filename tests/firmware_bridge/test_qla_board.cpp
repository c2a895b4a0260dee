#include <array>
#include <catch2/catch.hpp>

#include "fake_plant.hpp"
#include "ts/firmware_bridge/qla_board.hpp"

using namespace ts::fw;
namespace st = ts::fw::qla::status;
namespace sw = ts::fw::qla::status_write;

namespace {
constexpr std::int64_t ms = 1'000'000;
constexpr std::uint16_t kStatus = 0;
constexpr std::uint16_t kWatchdog = 3;

// Power-up as the dVRK IO does it: watchdog, relay, board power, then amplifier enables.
void power_up(QlaBoard& b, ts::test::FakePlant& p, std::int64_t t) {
  b.write_quadlet(kWatchdog, *qla::watchdog::ticks_from_ns(30 * ms), t, p);
  b.write_quadlet(kStatus, sw::safety_relay(true), t, p);
  b.write_quadlet(kStatus, sw::board_power(true), t, p);
  b.write_quadlet(kStatus, sw::kAllAmpsOn, t, p);
}
}  // namespace

TEST_CASE("Status carries axes, board id and the masked write fields", "[firmware_bridge][board]") {
  ts::test::FakePlant p;
  QlaBoard b(7, 8);
  b.start(0, p);
  const std::uint32_t s0 = b.read_quadlet(kStatus, 0, p);
  CHECK(st::axis_count(s0) == 4);
  CHECK(st::board_id(s0) == 7);
  CHECK((s0 & st::kBoardPowerEnable) == 0);
  CHECK(b.read_quadlet(4, 0, p) == qla::kHardwareVersionQla1);
  CHECK(b.read_quadlet(7, 0, p) == 8u);
  CHECK(b.read_quadlet(12, 0, p) == 0x80000000u);  // FPGA V2: bridge

  b.write_quadlet(kStatus, sw::safety_relay(true), 0, p);
  CHECK((b.status(0) & st::kSafetyRelayCommanded) != 0);
  CHECK((b.status(0) & st::kSafetyRelayClosed) == 0);  // relay still moving
  CHECK((b.status(5 * ms) & st::kSafetyRelayClosed) != 0);
  // A write whose power mask bit is clear leaves power alone.
  b.write_quadlet(kStatus, 0x00040000u, 5 * ms, p);
  CHECK((b.status(5 * ms) & st::kBoardPowerEnable) == 0);
  b.write_quadlet(kStatus, sw::board_power(true), 5 * ms, p);
  CHECK((b.status(5 * ms) & st::kBoardPowerEnable) != 0);
  CHECK((b.status(5 * ms) & st::kMotorVoltageGood) != 0);
  b.write_quadlet(kStatus, sw::safety_relay(false), 6 * ms, p);
  CHECK((b.status(6 * ms) & st::kMotorVoltageGood) == 0);
}

TEST_CASE("Amplifiers are refused without board power and held off 40 ms after mv_good", "[firmware_bridge][board]") {
  ts::test::FakePlant p;
  QlaBoard b(6, 8);
  b.start(0, p);
  b.write_quadlet(kStatus, sw::kAllAmpsOn, 0, p);
  CHECK(st::amps_requested(b.status(0)) == 0);
  CHECK(b.events().refused_amp_enables == 4);

  power_up(b, p, 1 * ms);  // relay closes at 3 ms: mv_good from 3 ms
  CHECK(st::amps_requested(b.status(1 * ms)) == 0xF);
  CHECK(st::amps_on(b.status(42 * ms)) == 0);
  CHECK(st::amps_on(b.status(43 * ms)) == 0xF);

  // Current command reaches the plant only with the amplifier on.
  b.write_quadlet(qla::axis_address(2, qla::AxisReg::dac), qla::dac::pack({true, false, false, {}, 0x8000 + 5243}),
                  20 * ms, p);
  b.update(20 * ms, p);
  CHECK_FALSE(p.last_drive(6, 1).amp_on);
  b.write_quadlet(kWatchdog, 0, 43 * ms, p);  // keep the watchdog out of this test
  b.update(43 * ms, p);
  CHECK(p.last_drive(6, 1).amp_on);
  CHECK(p.last_drive(6, 1).current_A == Approx(1.0).epsilon(1e-3));

  // Board power off drops the enables.
  b.write_quadlet(kStatus, sw::board_power(false), 50 * ms, p);
  CHECK(st::amps_requested(b.status(50 * ms)) == 0);
}

TEST_CASE("Watchdog expires after the programmed period and is sticky", "[firmware_bridge][board]") {
  ts::test::FakePlant p;
  QlaBoard b(6, 8);
  b.start(0, p);
  power_up(b, p, 0);
  // Keep it alive with writes every 20 ms for 100 ms.
  for (std::int64_t t = 20 * ms; t <= 100 * ms; t += 20 * ms) {
    b.write_block(WriteBlock{6, {}, 0}, t);
  }
  CHECK((b.status(100 * ms) & st::kWatchdogTimeout) == 0);
  CHECK(st::amps_on(b.status(100 * ms)) == 0xF);
  // No write for 30 ms + a tick: expired, amplifiers off.
  (void)b.read_quadlet(kStatus, 130 * ms + 10'000, p);
  const std::uint32_t s = b.status(131 * ms);
  CHECK((s & st::kWatchdogTimeout) != 0);
  CHECK(st::amps_on(s) == 0);
  CHECK(st::amps_requested(s) == 0);
  CHECK(b.events().watchdog_expiries == 1);
  // Further writes do not clear it ...
  b.write_block(WriteBlock{6, {}, 0}, 135 * ms);
  CHECK((b.status(135 * ms) & st::kWatchdogTimeout) != 0);
  // ... an amplifier enable does.
  b.write_quadlet(kStatus, sw::kAllAmpsOn, 136 * ms, p);
  CHECK((b.status(136 * ms) & st::kWatchdogTimeout) == 0);
  CHECK(st::amps_on(b.status(136 * ms)) == 0xF);

  SECTION("a period of 0 disables it") {
    b.write_quadlet(kWatchdog, 0, 140 * ms, p);
    (void)b.read_quadlet(kStatus, 1000 * ms, p);
    CHECK((b.status(1000 * ms) & st::kWatchdogTimeout) == 0);
  }
}

TEST_CASE("Encoder preload, 24-bit wrap with sticky overflow, pots and currents", "[firmware_bridge][board]") {
  ts::test::FakePlant p;
  p.set(6, 0, {1000, 0.0, 2.25, 0.0});
  QlaBoard b(6, 8);
  b.start(0, p);  // encoders read 0 at start
  CHECK(qla::encoder::to_counts(b.read_quadlet(qla::axis_address(1, qla::AxisReg::encoder_position), 0, p)) == 0);
  p.set(6, 0, {1500, 0.0, 2.25, 0.0});
  CHECK(qla::encoder::to_counts(b.read_quadlet(qla::axis_address(1, qla::AxisReg::encoder_position), 0, p)) == 500);

  b.write_quadlet(qla::axis_address(1, qla::AxisReg::encoder_preload), *qla::encoder::preload(-123456), 0, p);
  CHECK(qla::encoder::to_counts(b.read_quadlet(qla::axis_address(1, qla::AxisReg::encoder_position), 0, p)) == -123456);

  p.set(6, 0, {1500 + 123456 + (1 << 23), 0.0, 2.25, 0.0});  // past +2^23 - 1
  const std::uint32_t w = b.read_quadlet(qla::axis_address(1, qla::AxisReg::encoder_position), 0, p);
  CHECK(qla::encoder::overflow(w));
  CHECK(qla::encoder::to_counts(w) == -(1 << 23));  // wrapped
  p.set(6, 0, {1500, 0.0, 2.25, 0.0});
  CHECK(qla::encoder::overflow(b.read_quadlet(qla::axis_address(1, qla::AxisReg::encoder_position), 0, p)));
  b.write_quadlet(qla::axis_address(1, qla::AxisReg::encoder_preload), *qla::encoder::preload(0), 0, p);
  CHECK_FALSE(qla::encoder::overflow(b.read_quadlet(qla::axis_address(1, qla::AxisReg::encoder_position), 0, p)));

  const std::uint32_t adc = b.read_quadlet(qla::axis_address(1, qla::AxisReg::adc), 0, p);
  CHECK(qla::adc::pot_bits(adc) == 32768);      // 2.25 V of 4.5 V
  CHECK(qla::adc::current_bits(adc) == 32768);  // 0 A
}

TEST_CASE("Block read: timestamp since the previous read, Rev 8 motor status", "[firmware_bridge][board]") {
  ts::test::FakePlant p;
  QlaBoard b(6, 8);
  b.start(0, p);
  std::array<std::uint32_t, 32> q{};
  b.read_block(q, 1 * ms, p);
  CHECK(q[0] == 49152);  // 1 ms of 49.152 MHz
  b.read_block(q, 1 * ms + 666'667, p);
  CHECK(q[0] == 32768);  // one 1.5 kHz period
  CHECK(q[1] == b.status(1 * ms + 666'667));
  CHECK((q[28] & 0xFFFF) == 0x8000);  // last command
}

TEST_CASE("Current safety check trips an axis after 50 ms of mismatch", "[firmware_bridge][board]") {
  ts::test::FakePlant p;
  QlaBoard b(6, 8);
  b.start(0, p);
  power_up(b, p, 0);
  b.write_quadlet(kWatchdog, 0, 0, p);
  b.update(50 * ms, p);
  REQUIRE(st::amps_on(b.status(50 * ms)) == 0xF);
  p.current_override = true;  // the motor draws nothing: open circuit
  p.set(6, 2, {0, 0.0, 2.0, 0.0});
  b.write_quadlet(qla::axis_address(3, qla::AxisReg::dac), qla::dac::pack({true, false, false, {}, 0x8000 + 5243}),
                  50 * ms, p);
  b.update(60 * ms, p);
  b.update(100 * ms, p);
  CHECK(st::safety_trips(b.status(100 * ms)) == 0);
  b.update(111 * ms, p);
  CHECK(st::safety_trips(b.status(111 * ms)) == 0x4);
  CHECK((st::amps_on(b.status(111 * ms)) & 0x4) == 0);
  CHECK(b.events().safety_trips == 1);
}
