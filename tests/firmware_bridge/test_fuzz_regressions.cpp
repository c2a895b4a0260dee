// Replays every input kept in tests/data/fuzz/codec (seeds and past fuzzer findings) through the
// same invariants as the libFuzzer target, in the normal and sanitizer test builds.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "codec_fuzz_checks.hpp"
#include "fake_plant.hpp"

TEST_CASE("Fuzz corpus and regressions keep the codec invariants", "[firmware_bridge][fuzz]") {
  const std::filesystem::path dir = std::filesystem::path(TS_TEST_DATA_DIR) / "fuzz" / "codec";
  REQUIRE(std::filesystem::is_directory(dir));
  ts::test::FakePlant plant;
  ts::fw::EmulatorConfig cfg;
  cfg.lockstep = true;
  ts::fw::BoardEmulator emulator(cfg, plant);
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (!entry.is_regular_file() || entry.path().extension() == ".md") {
      continue;
    }
    std::ifstream f(entry.path(), std::ios::binary);
    const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    INFO(entry.path().filename().string());
    const char* failure = ts::test::check_codec_invariants(emulator, bytes);
    CHECK(std::string(failure ? failure : "") == "");
    ++files;
  }
  CHECK(files >= 7);
}
