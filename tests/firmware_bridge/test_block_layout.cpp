#include <array>
#include <catch2/catch.hpp>
#include <vector>

#include "ts/firmware_bridge/block_layout.hpp"

using namespace ts::fw;

TEST_CASE("Read blocks have 20/28/32 quadlets by revision and round-trip", "[firmware_bridge][layout]") {
  CHECK(read_block_quads(6) == 20);
  CHECK(read_block_quads(7) == 28);
  CHECK(read_block_quads(8) == 32);
  CHECK(read_block_quads(9) == 32);
  ReadBlock b;
  b.timestamp = 1234;
  b.status = 0x47000000;
  b.digital_inputs = 0x5;
  b.temperature = 0x4646;
  for (std::size_t i = 0; i < 4; ++i) {
    b.axes[i] = {static_cast<std::uint16_t>(100 + i),
                 static_cast<std::uint16_t>(0x8000 + i),
                 static_cast<std::uint32_t>(0x800000 + i),
                 11,
                 12,
                 13,
                 14,
                 0x20000000u};
  }
  for (const int fw : {7, 8}) {
    std::vector<std::uint32_t> q(static_cast<std::size_t>(read_block_quads(fw)));
    REQUIRE(encode_read_block(b, fw, q) == q.size());
    CHECK(q[4] == (100u << 16 | 0x8000u));
    CHECK(q[9] == 0x800001u);
    ReadBlock back;
    REQUIRE(decode_read_block(q, fw, back));
    CHECK(back.axes[3].pot_bits == 103);
    CHECK(back.axes[2].qtr5 == 13);
    CHECK(back.axes[1].motor_status == (fw >= 8 ? 0x20000000u : 0u));
    CHECK_FALSE(decode_read_block({q.data(), q.size() - 1}, fw, back));
  }
}

TEST_CASE("Write blocks: Rev 8 header and broadcast slices", "[firmware_bridge][layout]") {
  WriteBlock w6{6, {0x80001111u, 0x80002222u, 0x80003333u, 0x80004444u}, 0x000C0000u};
  WriteBlock w7{7, {0x80005555u, 0, 0, 0}, 0};
  SECTION("Rev 8: 6 quadlets with header (id << 8) | 6; 2 boards -> 12 quadlets") {
    std::vector<std::uint32_t> bc(12);
    REQUIRE(encode_write_block(w6, 8, {bc.data(), 6}) == 6);
    REQUIRE(encode_write_block(w7, 8, {bc.data() + 6, 6}) == 6);
    CHECK(bc[0] == 0x0606u);
    CHECK(bc[6] == 0x0706u);
    WriteBlock out;
    REQUIRE(find_write_block(bc, 8, 7, 1, out));
    CHECK(out.dac[0] == 0x80005555u);
    REQUIRE(find_write_block(bc, 8, 6, 0, out));
    CHECK(out.control == 0x000C0000u);
    CHECK_FALSE(find_write_block(bc, 8, 5, 0, out));
    bc[0] = 0x06FF;  // a header claiming more than the block holds
    CHECK_FALSE(find_write_block(bc, 8, 7, 1, out));
  }
  SECTION("Rev 7: 5 quadlets, slice by rank") {
    std::vector<std::uint32_t> bc(10);
    REQUIRE(encode_write_block(w6, 7, {bc.data(), 5}) == 5);
    REQUIRE(encode_write_block(w7, 7, {bc.data() + 5, 5}) == 5);
    WriteBlock out;
    REQUIRE(find_write_block(bc, 7, 7, 1, out));
    CHECK(out.dac[0] == 0x80005555u);
    CHECK_FALSE(find_write_block(bc, 7, 8, 2, out));
  }
  CHECK(write_block_quads(6) == 0);
}

TEST_CASE("Velocity words: 26-bit period at 49.152 MHz with direction", "[firmware_bridge][layout]") {
  const auto v = velocity_word_for(1000.0);
  CHECK_FALSE(v.overflow);
  CHECK(v.positive);
  CHECK(v.period_ticks == 196608);  // 4 counts per cycle / 1000 counts/s at 49.152 MHz
  CHECK(velocity_counts_per_s(decode_velocity(encode_velocity(v))) == Approx(1000.0).epsilon(1e-6));
  const auto back = velocity_word_for(-250.0);
  CHECK_FALSE(back.positive);
  CHECK(velocity_counts_per_s(back) == Approx(-250.0).epsilon(1e-5));
  const auto stopped = velocity_word_for(0.0);
  CHECK(stopped.overflow);
  CHECK(velocity_counts_per_s(stopped) == 0.0);
  auto change = v;
  change.direction_change = true;
  CHECK(velocity_counts_per_s(change) == 0.0);
  CHECK(encode_velocity(v) >> 30 == 1u);
}
