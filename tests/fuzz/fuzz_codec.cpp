// libFuzzer target: the request and response decoders, and the board emulator's request handling
// (decoder + register semantics) on arbitrary datagrams. Built with clang and -fsanitize=fuzzer,
// address,undefined (scripts/fuzz.sh). Every input that ever failed is kept in
// tests/data/fuzz/codec/ and replayed by test_fuzz_regressions in the normal test suite.
#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "codec_fuzz_checks.hpp"
#include "fake_plant.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static ts::test::FakePlant plant;
  static ts::fw::BoardEmulator emulator(
      [] {
        ts::fw::EmulatorConfig c;
        c.lockstep = true;
        return c;
      }(),
      plant);
  if (const char* failure = ts::test::check_codec_invariants(emulator, {data, size})) {
    std::fprintf(stderr, "fuzz_codec: %s\n", failure);
    __builtin_trap();
  }
  return 0;
}
