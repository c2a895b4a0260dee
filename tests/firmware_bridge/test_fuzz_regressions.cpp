// Replays every input kept in tests/data/fuzz/codec (seeds and past fuzzer findings) through the
// same checks as the libFuzzer target, in the normal (and sanitizer) test builds.
#include <array>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

#include "fake_plant.hpp"
#include "ts/firmware_bridge/board_emulator.hpp"
#include "ts/firmware_bridge/codec.hpp"

TEST_CASE("Fuzz corpus and regressions decode safely and get well-formed replies", "[firmware_bridge][fuzz]") {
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
    const auto req = ts::fw::decode_request(bytes);
    if (req && !req.value.block.empty()) {
      CHECK(req.value.block.data() + req.value.block.size() <= bytes.data() + bytes.size());
    }
    const auto resp = ts::fw::decode_response(bytes);
    if (resp) {
      CHECK(resp.value.block.size() == resp.value.data_length);
    }
    std::array<std::uint8_t, ts::fw::kMaxDatagramBytes> reply{};
    const std::size_t n = emulator.handle(bytes, reply);
    if (n > 0) {
      CHECK(ts::fw::decode_response({reply.data(), n}));
    }
    ++files;
  }
  CHECK(files > 0);
}
