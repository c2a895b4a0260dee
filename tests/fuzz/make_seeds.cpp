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
  auto put = [&](const char* name, std::size_t n) {
    std::ofstream(dir + "/" + name, std::ios::binary)
        .write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(n));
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
