#include <array>
#include <catch2/catch.hpp>
#include <cstdint>
#include <vector>

#include "ts/firmware_bridge/codec.hpp"
#include "ts/firmware_bridge/crc.hpp"

using namespace ts::fw;

namespace {
using Buf = std::array<std::uint8_t, kMaxDatagramBytes>;
std::span<const std::uint8_t> view(const Buf& b, std::size_t n) { return {b.data(), n}; }
}  // namespace

TEST_CASE("Requests round-trip with the documented UDP payload sizes", "[firmware_bridge][codec]") {
  Buf b{};
  const Control nf{true, 3};

  SECTION("quadlet read: 18 bytes") {
    const auto n = encode_quadlet_read(b, nf, 5, 17, 0x0004);
    REQUIRE(n == 18);
    CHECK(b[0] == 0x01);
    CHECK(b[1] == 3);
    CHECK(load_be32(b.data() + 2) == (0xFFC5u << 16 | 17u << 10 | 4u << 4));
    CHECK(load_be32(b.data() + 6) == 0xFFD00000u);
    const auto d = decode_request(view(b, n));
    REQUIRE(d);
    CHECK(d.value.tcode == TCode::quadlet_read);
    CHECK(d.value.node == 5);
    CHECK(d.value.tl == 17);
    CHECK(d.value.address == 4);
    CHECK(d.value.control.no_forward);
    CHECK(d.value.control.bus_generation == 3);
    CHECK(d.value.src_id == kHostId);
  }
  SECTION("quadlet write: 22 bytes") {
    const auto n = encode_quadlet_write(b, {}, kBroadcastNode, 63, 11, 0xA9FE0064u);
    REQUIRE(n == 22);
    const auto d = decode_request(view(b, n));
    REQUIRE(d);
    CHECK(d.value.tcode == TCode::quadlet_write);
    CHECK(d.value.node == kBroadcastNode);
    CHECK(d.value.quadlet == 0xA9FE0064u);
  }
  SECTION("block read: 22 bytes") {
    const auto n = encode_block_read(b, {}, 1, 2, 0, 128);
    REQUIRE(n == 22);
    const auto d = decode_request(view(b, n));
    REQUIRE(d);
    CHECK(d.value.tcode == TCode::block_read);
    CHECK(d.value.data_length == 128);
  }
  SECTION("block write: 26 + N bytes") {
    const std::vector<std::uint32_t> quads{0x00000606u, 0x80008000u, 2, 3, 4, 0x000C0000u};
    const auto n = encode_block_write(b, {}, 0, 9, 0, quads);
    REQUIRE(n == 26 + 4 * quads.size());
    const auto d = decode_request(view(b, n));
    REQUIRE(d);
    CHECK(d.value.tcode == TCode::block_write);
    CHECK(d.value.data_length == 24);
    std::array<std::uint32_t, 6> back{};
    CHECK(block_to_quads(d.value.block, back) == 6);
    CHECK(std::equal(back.begin(), back.end(), quads.begin()));
  }
  SECTION("the host sends correct CRCs") {
    REQUIRE(encode_quadlet_write(b, {}, 2, 1, 0, 0x12345678u) == 22);
    CHECK(load_be32(b.data() + 2 + 16) == crc32_ieee1394({b.data() + 2, 16}));
  }
}

TEST_CASE("Responses round-trip with the documented sizes and trailer", "[firmware_bridge][codec]") {
  Buf b{};
  const Trailer t{trailer_flag::kNoForwardEcho, 7, 1, 2, 0x1234, 0xABCD};
  SECTION("quadlet response: 28 bytes, CRC 0 like the boards") {
    const auto n = encode_quadlet_response(b, kHostId, 33, 4, 0x514C4131u, t);
    REQUIRE(n == 28);
    CHECK(load_be32(b.data() + 16) == 0);
    const auto d = decode_response(view(b, n));
    REQUIRE(d);
    CHECK(d.value.tcode == TCode::quadlet_response);
    CHECK(d.value.tl == 33);
    CHECK(d.value.src_node == 4);
    CHECK(d.value.quadlet == 0x514C4131u);
    CHECK(d.value.trailer.flags == trailer_flag::kNoForwardEcho);
    CHECK(d.value.trailer.bus_generation == 7);
    CHECK(d.value.trailer.receive_time == 0x1234);
    CHECK(d.value.trailer.total_time == 0xABCD);
  }
  SECTION("block response: 32 + N bytes, with CRCs when asked") {
    std::vector<std::uint32_t> quads(32);
    for (std::size_t i = 0; i < quads.size(); ++i) {
      quads[i] = static_cast<std::uint32_t>(i * 0x01010101u);
    }
    const auto n = encode_block_response(b, kHostId, 1, 0, quads, t, /*with_crc=*/true);
    REQUIRE(n == 32 + 128);
    const auto d = decode_response(view(b, n));
    REQUIRE(d);
    CHECK(d.value.data_length == 128);
    std::vector<std::uint32_t> back(32);
    block_to_quads(d.value.block, back);
    CHECK(back == quads);
  }
}

TEST_CASE("Malformed datagrams are rejected with their reason", "[firmware_bridge][codec]") {
  Buf b{};
  DecodeStats stats;
  SECTION("requests") {
    auto n = encode_quadlet_read(b, {}, 0, 0, 0);
    stats.count(decode_request(view(b, n - 1)).error);
    CHECK(decode_request(view(b, n - 1)).error == DecodeError::too_short);
    CHECK(decode_request(view(b, n + 1)).error == DecodeError::too_long);
    b[2 + 13] ^= 0x01;  // corrupt the header CRC
    CHECK(decode_request(view(b, n)).error == DecodeError::bad_header_crc);

    n = encode_quadlet_read(b, {}, 0, 0, 0);
    store_be32(b.data() + 2 + 12, 0);  // CRC 0 = not computed: accepted
    CHECK(decode_request(view(b, n)).error == DecodeError::none);

    store_be32(b.data() + 2, 0x1234u << 16 | 4u << 4);  // dest outside the 0xFFC0 bus
    CHECK(decode_request(view(b, n)).error == DecodeError::bad_destination);

    n = encode_quadlet_read(b, {}, 0, 0, 0);
    b[2 + 3] = static_cast<std::uint8_t>(6u << 4);  // a response tcode sent to a board
    store_be32(b.data() + 2 + 12, 0);
    CHECK(decode_request(view(b, n)).error == DecodeError::bad_tcode);

    const std::vector<std::uint32_t> quads{1, 2, 3};
    n = encode_block_write(b, {}, 0, 0, 0, quads);
    CHECK(decode_request(view(b, n - 4)).error == DecodeError::too_short);
    b[2 + 20 + 5] ^= 0x40;  // data corrupted: data CRC no longer matches
    CHECK(decode_request(view(b, n)).error == DecodeError::bad_data_crc);
    n = encode_block_write(b, {}, 0, 0, 0, quads);
    store_be32(b.data() + 2 + 12, 13u << 16);  // not a quadlet multiple
    CHECK(decode_request(view(b, n)).error == DecodeError::bad_block_length);
    store_be32(b.data() + 2 + 12, 0xFFFCu << 16);  // beyond the payload limit
    CHECK(decode_request(view(b, n)).error == DecodeError::bad_block_length);
  }
  SECTION("responses") {
    const auto n = encode_quadlet_response(b, kHostId, 1, 0, 42, {});
    CHECK(decode_response(view(b, 8)).error == DecodeError::trailer_only);
    CHECK(decode_response(view(b, n - 1)).error == DecodeError::too_short);
    CHECK(decode_response(view(b, n + 4)).error == DecodeError::too_long);
    const auto m = encode_quadlet_response(b, 0xFFC1, 1, 0, 42, {});  // not addressed to the host
    CHECK(decode_response(view(b, m)).error == DecodeError::bad_destination);
    std::vector<std::uint32_t> q(4, 7);
    const auto k = encode_block_response(b, kHostId, 1, 0, q, {}, true);
    b[20 + 2] ^= 1;
    CHECK(decode_response(view(b, k)).error == DecodeError::bad_data_crc);
    store_be32(b.data() + 12, 16u << 16);
    store_be32(b.data() + 16, 0);
    CHECK(decode_response(view(b, k - 4)).error == DecodeError::too_short);
  }
  SECTION("encoders refuse what they cannot represent") {
    CHECK(encode_quadlet_read(b, {}, 64, 0, 0) == 0);
    CHECK(encode_quadlet_read(b, {}, 0, 64, 0) == 0);
    CHECK(encode_block_read(b, {}, 0, 0, 0, 6) == 0);
    CHECK(encode_block_write(b, {}, 0, 0, 0, {}) == 0);
    std::array<std::uint8_t, 10> tiny{};
    CHECK(encode_quadlet_read(tiny, {}, 0, 0, 0) == 0);
  }
  CHECK(to_string(DecodeError::bad_data_crc) == "bad_data_crc");
}
