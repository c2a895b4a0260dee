// The tissue-scan command line: subcommands, shared error conventions.
//
// Exit codes: 0 success; 1 runtime failure (bad file, device, fault); 2 usage error (unknown
// subcommand or option, bad value). Messages go to stderr and name the argument or file and what
// to do. `--json` everywhere means exactly one JSON object on stdout, everything else on stderr.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "ts/io/errors.hpp"

namespace ts::app {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

/// A subcommand adds its options to `sub` and returns the action run after a successful parse.
using Action = std::function<int()>;
struct Subcommand {
  const char* name;
  const char* summary;
  std::function<Action(CLI::App& sub)> setup;
};

/// A CLI11 validator from a parser that throws io::InputError: bad values are usage errors (exit 2).
template <typename Parse>
CLI::Validator parses_as(const char* description, Parse parse) {
  return CLI::Validator(
      [parse](std::string& value) {
        try {
          (void)parse(value);
          return std::string();
        } catch (const io::InputError& e) {
          return std::string(e.what());
        }
      },
      description);
}

/// A comma-separated list of distinct CANopen node ids (1..127), e.g. "1,2,3"; throws
/// io::InputError naming `option` and the bad item.
[[nodiscard]] std::vector<int> parse_node_ids(const std::string& text, const std::string& option);
/// A comma-separated list of distinct FPGA board ids (0..15), e.g. "6,7"; throws io::InputError.
[[nodiscard]] std::vector<std::uint8_t> parse_board_ids(const std::string& text, const std::string& option);

/// Creates the output directory of `-o DIR` if missing; throws io::InputError naming it when that fails.
void ensure_output_dir(const std::string& dir);

/// One-line description of this build (version, git, build type, compiler, SIMD targets).
[[nodiscard]] std::string version_line();

Subcommand info_subcommand();
Subcommand board_emulator_subcommand();
Subcommand boards_subcommand();
Subcommand disparity_subcommand();
Subcommand cloud_subcommand();
Subcommand stage_subcommand();
Subcommand sim_subcommand();
Subcommand servo_bench_subcommand();
Subcommand track_subcommand();
Subcommand calibrate_subcommand();
Subcommand plan_subcommand();
Subcommand scan_subcommand();
Subcommand replay_subcommand();
Subcommand capture_subcommand();
Subcommand eval_subcommand();
/// Adds `sim track` to the sim subcommand; the action returns -1 when `track` was not chosen.
Action add_sim_track(CLI::App& sim);

}  // namespace ts::app
