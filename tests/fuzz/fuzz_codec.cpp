// libFuzzer target: the request and response decoders, and the board emulator's request handling
// (decoder + register semantics) on arbitrary datagrams. Built with clang and -fsanitize=fuzzer,
// address,undefined (scripts/fuzz.sh). Every input that ever crashed is kept in
// tests/data/fuzz/codec/ and replayed by test_fuzz_regressions in the normal test suite.
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "fake_plant.hpp"
#include "ts/firmware_bridge/board_emulator.hpp"
#include "ts/firmware_bridge/codec.hpp"

namespace {

void check_request_view(const ts::fw::Decoded<ts::fw::Request>& d, std::span<const std::uint8_t> in) {
  if (d && !d.value.block.empty()) {
    // A decoded block must lie inside the datagram.
    if (d.value.block.data() < in.data() || d.value.block.data() + d.value.block.size() > in.data() + in.size()) {
      __builtin_trap();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> in(data, size);
  const auto req = ts::fw::decode_request(in);
  check_request_view(req, in);
  const auto resp = ts::fw::decode_response(in);
  if (resp && resp.value.block.size() != resp.value.data_length) {
    __builtin_trap();
  }
  static ts::test::FakePlant plant;
  static ts::fw::BoardEmulator emulator(
      [] {
        ts::fw::EmulatorConfig c;
        c.lockstep = true;
        return c;
      }(),
      plant);
  std::array<std::uint8_t, ts::fw::kMaxDatagramBytes> reply{};
  const std::size_t n = emulator.handle(in, reply);
  if (n > reply.size()) {
    __builtin_trap();
  }
  if (n > 0 && !ts::fw::decode_response({reply.data(), n})) {
    __builtin_trap();  // the emulator must only ever send well-formed replies
  }
  return 0;
}
