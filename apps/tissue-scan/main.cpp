// tissue-scan: entry point. Wiring only: parse, pick the subcommand, map errors to exit codes.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "cli.hpp"
#include "ts/io/errors.hpp"

namespace {

std::vector<ts::app::Subcommand> all_subcommands() {
  return {ts::app::info_subcommand(),      ts::app::board_emulator_subcommand(), ts::app::boards_subcommand(),
          ts::app::disparity_subcommand(), ts::app::cloud_subcommand(),          ts::app::stage_subcommand(),
          ts::app::sim_subcommand(),       ts::app::servo_bench_subcommand(),    ts::app::track_subcommand(),
          ts::app::calibrate_subcommand(), ts::app::plan_subcommand(),           ts::app::scan_subcommand(),
          ts::app::replay_subcommand(),    ts::app::capture_subcommand(),        ts::app::eval_subcommand()};
}

std::string subcommand_names(const std::vector<ts::app::Subcommand>& subs) {
  std::string names;
  for (const auto& s : subs) {
    names += names.empty() ? s.name : std::string(", ") + s.name;
  }
  return names;
}

int usage_error(const std::string& message) {
  std::fprintf(stderr, "tissue-scan: %s\nRun 'tissue-scan --help' for the subcommands and options.\n", message.c_str());
  return ts::app::kExitUsage;
}

int run(int argc, char** argv) {
  CLI::App app{
      "tissue-scan: autonomous ultrasound tissue scanning under free-form motion on the dVRK\n"
      "(Zhan, Cartucho, Giannarou). Run 'tissue-scan <subcommand> --help' for details.",
      "tissue-scan"};
  app.set_version_flag("--version", ts::app::version_line(), "Print the version and build facts, then exit");
  app.require_subcommand(0, 1);
  app.fallthrough(false);

  const auto subs = all_subcommands();
  ts::app::Action action;
  for (const auto& s : subs) {
    CLI::App* sub = app.add_subcommand(s.name, s.summary);
    auto make = s.setup(*sub);
    sub->callback([&action, make] { action = make; });
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ExtrasError& e) {
    // An unexpected positional word before any subcommand is an unknown subcommand.
    const auto extras = app.remaining();
    if (app.get_subcommands().empty() && !extras.empty() && !extras.front().starts_with("-")) {
      return usage_error("unknown subcommand '" + extras.front() + "' (available: " + subcommand_names(subs) + ")");
    }
    return usage_error(e.what());
  } catch (const CLI::ParseError& e) {
    return usage_error(e.what());
  }

  if (!action) {
    std::fputs(app.help().c_str(), stderr);
    return usage_error("no subcommand given (available: " + subcommand_names(subs) + ")");
  }
  try {
    return action();
  } catch (const ts::io::InputError& e) {
    std::fprintf(stderr, "tissue-scan: error: %s\n", e.what());
    return ts::app::kExitFailure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tissue-scan: error: %s\n", e.what());
    return ts::app::kExitFailure;
  }
}

}  // namespace

int main(int argc, char** argv) {
  // What run() does not catch (an option table the parser refuses, memory exhausted while setting
  // up) still ends with a message and an exit code, not std::terminate.
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tissue-scan: internal error: %s\n", e.what());
  } catch (...) {
    std::fprintf(stderr, "tissue-scan: internal error: unknown exception\n");
  }
  return ts::app::kExitFailure;
}
