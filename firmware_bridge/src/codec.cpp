#include "ts/firmware_bridge/codec.hpp"

#include <algorithm>
#include <array>

#include "ts/firmware_bridge/crc.hpp"

namespace ts::fw {
namespace {

constexpr std::size_t kQuadReadBytes = kPrefixBytes + 16;
constexpr std::size_t kQuadWriteBytes = kPrefixBytes + 20;
constexpr std::size_t kBlockReadBytes = kPrefixBytes + 20;
constexpr std::size_t kBlockWriteHeaderBytes = kPrefixBytes + 20;  // + N data + 4 data CRC
constexpr std::size_t kQuadResponseBytes = 20 + kTrailerBytes;
constexpr std::size_t kBlockResponseHeaderBytes = 20;  // + N data + 4 data CRC + trailer

std::uint32_t crc_of(const std::uint8_t* p, std::size_t n) noexcept { return crc32_ieee1394({p, n}); }

std::uint32_t header_q0(std::uint16_t dest_id, std::uint8_t tl, TCode tcode) noexcept {
  return static_cast<std::uint32_t>(dest_id) << 16 | static_cast<std::uint32_t>(tl & 0x3F) << 10 |
         static_cast<std::uint32_t>(tcode) << 4;
}

// Writes prefix + Q0..Q2 of a request; returns a pointer to Q0.
std::uint8_t* put_request_header(std::uint8_t* out, const Control& c, std::uint8_t node, std::uint8_t tl, TCode tcode,
                                 std::uint64_t address) noexcept {
  out[0] = c.no_forward ? 0x01 : 0x00;
  out[1] = c.bus_generation;
  std::uint8_t* q = out + kPrefixBytes;
  store_be32(q, header_q0(static_cast<std::uint16_t>(kNodeIdBase | (node & 0x3F)), tl, tcode));
  store_be32(q + 4, static_cast<std::uint32_t>(kHostId) << 16 | static_cast<std::uint32_t>((address >> 32) & 0xFFFF));
  store_be32(q + 8, static_cast<std::uint32_t>(address & 0xFFFFFFFFu));
  return q;
}

bool args_ok(std::uint8_t node, std::uint8_t tl, std::uint64_t address) noexcept {
  return node <= 0x3F && tl <= 0x3F && address < (std::uint64_t{1} << 48);
}

void put_trailer(std::uint8_t* p, const Trailer& t) noexcept {
  p[0] = t.flags;
  p[1] = t.bus_generation;
  p[2] = t.state_glitches;
  p[3] = t.packet_errors;
  p[4] = static_cast<std::uint8_t>(t.receive_time >> 8);
  p[5] = static_cast<std::uint8_t>(t.receive_time);
  p[6] = static_cast<std::uint8_t>(t.total_time >> 8);
  p[7] = static_cast<std::uint8_t>(t.total_time);
}

Trailer get_trailer(const std::uint8_t* p) noexcept {
  return {p[0],
          p[1],
          p[2],
          p[3],
          static_cast<std::uint16_t>(p[4] << 8 | p[5]),
          static_cast<std::uint16_t>(p[6] << 8 | p[7])};
}

// A received CRC of 0 means "not computed" (the boards always send 0).
bool crc_ok(std::uint32_t received, const std::uint8_t* p, std::size_t n) noexcept {
  return received == 0 || received == crc_of(p, n);
}

bool block_length_ok(std::uint32_t len, std::size_t limit) noexcept { return len > 0 && len % 4 == 0 && len <= limit; }

}  // namespace

std::string_view to_string(DecodeError e) noexcept {
  static constexpr std::array<std::string_view, kDecodeErrorCount> kNames{
      "none",           "too_short",    "too_long",        "bad_tcode",   "bad_block_length",
      "bad_header_crc", "bad_data_crc", "bad_destination", "trailer_only"};
  const auto i = static_cast<std::size_t>(e);
  return i < kNames.size() ? kNames[i] : "unknown";
}

std::uint64_t DecodeStats::total_rejected() const noexcept {
  std::uint64_t n = 0;
  for (const auto r : rejected) {
    n += r;
  }
  return n;
}

std::size_t block_to_quads(std::span<const std::uint8_t> block, std::span<std::uint32_t> out) noexcept {
  const std::size_t n = std::min(block.size() / 4, out.size());
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = load_be32(block.data() + 4 * i);
  }
  return n;
}

std::size_t encode_quadlet_read(std::span<std::uint8_t> out, const Control& c, std::uint8_t node, std::uint8_t tl,
                                std::uint64_t address) noexcept {
  if (out.size() < kQuadReadBytes || !args_ok(node, tl, address)) {
    return 0;
  }
  std::uint8_t* q = put_request_header(out.data(), c, node, tl, TCode::quadlet_read, address);
  store_be32(q + 12, crc_of(q, 12));
  return kQuadReadBytes;
}

std::size_t encode_quadlet_write(std::span<std::uint8_t> out, const Control& c, std::uint8_t node, std::uint8_t tl,
                                 std::uint64_t address, std::uint32_t data) noexcept {
  if (out.size() < kQuadWriteBytes || !args_ok(node, tl, address)) {
    return 0;
  }
  std::uint8_t* q = put_request_header(out.data(), c, node, tl, TCode::quadlet_write, address);
  store_be32(q + 12, data);
  store_be32(q + 16, crc_of(q, 16));
  return kQuadWriteBytes;
}

std::size_t encode_block_read(std::span<std::uint8_t> out, const Control& c, std::uint8_t node, std::uint8_t tl,
                              std::uint64_t address, std::uint16_t bytes) noexcept {
  if (out.size() < kBlockReadBytes || !args_ok(node, tl, address) || !block_length_ok(bytes, kMaxReadBlockBytes)) {
    return 0;
  }
  std::uint8_t* q = put_request_header(out.data(), c, node, tl, TCode::block_read, address);
  store_be32(q + 12, static_cast<std::uint32_t>(bytes) << 16);
  store_be32(q + 16, crc_of(q, 16));
  return kBlockReadBytes;
}

std::size_t encode_block_write(std::span<std::uint8_t> out, const Control& c, std::uint8_t node, std::uint8_t tl,
                               std::uint64_t address, std::span<const std::uint32_t> quads) noexcept {
  const std::size_t bytes = quads.size() * 4;
  const std::size_t total = kBlockWriteHeaderBytes + bytes + 4;
  if (out.size() < total || !args_ok(node, tl, address) ||
      !block_length_ok(static_cast<std::uint32_t>(bytes), kMaxWriteBlockBytes)) {
    return 0;
  }
  std::uint8_t* q = put_request_header(out.data(), c, node, tl, TCode::block_write, address);
  store_be32(q + 12, static_cast<std::uint32_t>(bytes) << 16);
  store_be32(q + 16, crc_of(q, 16));
  std::uint8_t* d = q + 20;
  for (std::size_t i = 0; i < quads.size(); ++i) {
    store_be32(d + 4 * i, quads[i]);
  }
  store_be32(d + bytes, crc_of(d, bytes));
  return total;
}

Decoded<Request> decode_request(std::span<const std::uint8_t> dg) noexcept {
  Decoded<Request> r;
  if (dg.size() < kQuadReadBytes) {
    r.error = DecodeError::too_short;
    return r;
  }
  const std::uint8_t* q = dg.data() + kPrefixBytes;
  Request& req = r.value;
  req.control.no_forward = (dg[0] & 0x01) != 0;
  req.control.bus_generation = dg[1];
  const std::uint32_t q0 = load_be32(q);
  const std::uint32_t q1 = load_be32(q + 4);
  const auto dest_id = static_cast<std::uint16_t>(q0 >> 16);
  req.tl = static_cast<std::uint8_t>((q0 >> 10) & 0x3F);
  req.tcode = static_cast<TCode>((q0 >> 4) & 0xF);
  req.src_id = static_cast<std::uint16_t>(q1 >> 16);
  req.address = static_cast<std::uint64_t>(q1 & 0xFFFF) << 32 | load_be32(q + 8);
  if ((dest_id & 0xFFC0) != kNodeIdBase) {
    r.error = DecodeError::bad_destination;
    return r;
  }
  req.node = static_cast<std::uint8_t>(dest_id & 0x3F);

  switch (req.tcode) {
    case TCode::quadlet_read:
      if (dg.size() != kQuadReadBytes) {
        r.error = DecodeError::too_long;
      } else if (!crc_ok(load_be32(q + 12), q, 12)) {
        r.error = DecodeError::bad_header_crc;
      }
      return r;
    case TCode::quadlet_write:
      if (dg.size() != kQuadWriteBytes) {
        r.error = dg.size() < kQuadWriteBytes ? DecodeError::too_short : DecodeError::too_long;
      } else if (!crc_ok(load_be32(q + 16), q, 16)) {
        r.error = DecodeError::bad_header_crc;
      } else {
        req.quadlet = load_be32(q + 12);
      }
      return r;
    case TCode::block_read:
    case TCode::block_write: {
      if (dg.size() < kBlockReadBytes) {
        r.error = DecodeError::too_short;
        return r;
      }
      const std::uint32_t len = load_be32(q + 12) >> 16;
      const bool write = req.tcode == TCode::block_write;
      if (!block_length_ok(len, write ? kMaxWriteBlockBytes : kMaxReadBlockBytes)) {
        r.error = DecodeError::bad_block_length;
        return r;
      }
      const std::size_t expected = write ? kBlockWriteHeaderBytes + len + 4 : kBlockReadBytes;
      if (dg.size() != expected) {
        r.error = dg.size() < expected ? DecodeError::too_short : DecodeError::too_long;
        return r;
      }
      if (!crc_ok(load_be32(q + 16), q, 16)) {
        r.error = DecodeError::bad_header_crc;
        return r;
      }
      req.data_length = static_cast<std::uint16_t>(len);
      if (write) {
        const std::uint8_t* d = q + 20;
        if (!crc_ok(load_be32(d + len), d, len)) {
          r.error = DecodeError::bad_data_crc;
          return r;
        }
        req.block = {d, len};
      }
      return r;
    }
    default:
      r.error = DecodeError::bad_tcode;
      return r;
  }
}

std::size_t encode_quadlet_response(std::span<std::uint8_t> out, std::uint16_t dest_id, std::uint8_t tl,
                                    std::uint8_t src_node, std::uint32_t data, const Trailer& trailer, bool with_crc,
                                    std::uint8_t rcode) noexcept {
  if (out.size() < kQuadResponseBytes || tl > 0x3F || src_node > 0x3F || rcode > 0xF) {
    return 0;
  }
  std::uint8_t* q = out.data();
  store_be32(q, header_q0(dest_id, tl, TCode::quadlet_response));
  store_be32(q + 4, static_cast<std::uint32_t>(kNodeIdBase | src_node) << 16 | static_cast<std::uint32_t>(rcode) << 12);
  store_be32(q + 8, 0);
  store_be32(q + 12, data);
  store_be32(q + 16, with_crc ? crc_of(q, 16) : 0);
  put_trailer(q + 20, trailer);
  return kQuadResponseBytes;
}

std::size_t encode_block_response(std::span<std::uint8_t> out, std::uint16_t dest_id, std::uint8_t tl,
                                  std::uint8_t src_node, std::span<const std::uint32_t> quads, const Trailer& trailer,
                                  bool with_crc, std::uint8_t rcode) noexcept {
  const std::size_t bytes = quads.size() * 4;
  const std::size_t total = kBlockResponseHeaderBytes + bytes + 4 + kTrailerBytes;
  if (out.size() < total || tl > 0x3F || src_node > 0x3F || rcode > 0xF ||
      !block_length_ok(static_cast<std::uint32_t>(bytes), kMaxReadBlockBytes)) {
    return 0;
  }
  std::uint8_t* q = out.data();
  store_be32(q, header_q0(dest_id, tl, TCode::block_response));
  store_be32(q + 4, static_cast<std::uint32_t>(kNodeIdBase | src_node) << 16 | static_cast<std::uint32_t>(rcode) << 12);
  store_be32(q + 8, 0);
  store_be32(q + 12, static_cast<std::uint32_t>(bytes) << 16);
  store_be32(q + 16, with_crc ? crc_of(q, 16) : 0);
  std::uint8_t* d = q + 20;
  for (std::size_t i = 0; i < quads.size(); ++i) {
    store_be32(d + 4 * i, quads[i]);
  }
  store_be32(d + bytes, with_crc ? crc_of(d, bytes) : 0);
  put_trailer(d + bytes + 4, trailer);
  return total;
}

Decoded<Response> decode_response(std::span<const std::uint8_t> dg) noexcept {
  Decoded<Response> r;
  if (dg.size() == kTrailerBytes) {
    r.value.trailer = get_trailer(dg.data());
    r.error = DecodeError::trailer_only;
    return r;
  }
  if (dg.size() < kQuadResponseBytes) {
    r.error = DecodeError::too_short;
    return r;
  }
  const std::uint8_t* q = dg.data();
  Response& resp = r.value;
  const std::uint32_t q0 = load_be32(q);
  const std::uint32_t q1 = load_be32(q + 4);
  resp.dest_id = static_cast<std::uint16_t>(q0 >> 16);
  resp.tl = static_cast<std::uint8_t>((q0 >> 10) & 0x3F);
  resp.tcode = static_cast<TCode>((q0 >> 4) & 0xF);
  resp.src_node = static_cast<std::uint8_t>((q1 >> 16) & 0x3F);
  resp.rcode = static_cast<std::uint8_t>((q1 >> 12) & 0xF);
  if (resp.dest_id != kHostId || ((q1 >> 16) & 0xFFC0) != kNodeIdBase) {
    r.error = DecodeError::bad_destination;
    return r;
  }
  switch (resp.tcode) {
    case TCode::quadlet_response:
      if (dg.size() != kQuadResponseBytes) {
        r.error = DecodeError::too_long;
      } else if (!crc_ok(load_be32(q + 16), q, 16)) {
        r.error = DecodeError::bad_header_crc;
      } else {
        resp.quadlet = load_be32(q + 12);
        resp.trailer = get_trailer(q + 20);
      }
      return r;
    case TCode::block_response: {
      const std::uint32_t len = load_be32(q + 12) >> 16;
      if (!block_length_ok(len, kMaxReadBlockBytes)) {
        r.error = DecodeError::bad_block_length;
        return r;
      }
      const std::size_t expected = kBlockResponseHeaderBytes + len + 4 + kTrailerBytes;
      if (dg.size() != expected) {
        r.error = dg.size() < expected ? DecodeError::too_short : DecodeError::too_long;
        return r;
      }
      if (!crc_ok(load_be32(q + 16), q, 16)) {
        r.error = DecodeError::bad_header_crc;
        return r;
      }
      const std::uint8_t* d = q + 20;
      if (!crc_ok(load_be32(d + len), d, len)) {
        r.error = DecodeError::bad_data_crc;
        return r;
      }
      resp.data_length = static_cast<std::uint16_t>(len);
      resp.block = {d, len};
      resp.trailer = get_trailer(d + len + 4);
      return r;
    }
    default:
      r.error = DecodeError::bad_tcode;
      return r;
  }
}

}  // namespace ts::fw
