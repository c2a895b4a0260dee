// Writes the seed corpus for fuzz_codec: one well-formed datagram of every kind the protocol has
// (requests and responses), into the directory given as argv[1]. Run by scripts/fuzz.sh.
#include <array>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "ts/firmware_bridge/block_layout.hpp"
#include "ts/firmware_bridge/codec.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seeds DIR\n");
    return 2;
  }
  using namespace ts::fw;
  std::array<std::uint8_t, kMaxDatagramBytes> b{};
  const std::string dir = argv[1];
  auto write = [&](const std::string& name, const std::uint8_t* bytes, std::size_t n) {
    std::ofstream(dir + "/" + name, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes), static_cast<std::streamsize>(n));
  };
  // Each request also as a variant with its CRC fields zeroed (accepted, like the boards' own zero
  // CRCs), so that mutations are not all stopped by the CRC check.
  auto put = [&](const std::string& name, std::size_t n) {
    write(name, b.data(), n);
    if (name.find("response") == std::string::npos) {
      auto z = b;
      store_be32(z.data() + (n == 18 ? 14 : 18), 0);  // header CRC after the prefix + 3 or 4 quadlets
      if (n > 22) {
        store_be32(z.data() + n - 4, 0);  // block write data CRC
      }
      write(name + "_zero_crc", z.data(), n);
    }
  };
  put("seed_qread", encode_quadlet_read(b, {true, 1}, kBroadcastNode, 1, 4));
  put("seed_qwrite", encode_quadlet_write(b, {}, 0, 2, 0, 0x000C0000u));
  put("seed_bread", encode_block_read(b, {}, 1, 3, 0, 128));
  std::array<std::uint32_t, 12> bc{};
  (void)encode_write_block({6, {0x80008000u, 0, 0, 0}, 0x00030000u}, 8, {bc.data(), 6});
  (void)encode_write_block({7, {}, 0}, 8, {bc.data() + 6, 6});
  put("seed_bwrite_broadcast", encode_block_write(b, {}, kBroadcastNode, 4, 0, bc));
  put("seed_qresponse", encode_quadlet_response(b, kHostId, 5, 0, 0x514C4131u, {}));
  std::vector<std::uint32_t> q(32, 0x800000u);
  put("seed_bresponse", encode_block_response(b, kHostId, 6, 1, q, {}, true));
  return 0;
}
