// `tissue-scan info [--json]`: what this build is and what it will run on this machine: version,
// build, SIMD targets compiled and supported (the one dispatch picks), the rates table.
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "build_info.hpp"
#include "cli.hpp"
#include "ts/core/rates.hpp"
#include "ts/io/json_output.hpp"
#include "ts/kernels/dispatch.hpp"

namespace ts::app {

std::string version_line() {
  std::string targets;
  for (const auto& t : kernels::simd_targets()) {
    targets += (targets.empty() ? "" : " ") + t.name;
  }
  return std::string("tissue-scan ") + build::kVersion + " (git " + build::kGitDescribe + ", " + build::kBuildType +
         (build::kSanitized ? " + ASan/UBSan" : "") + ", " + build::kCompiler + ", SIMD " + targets + ")";
}

namespace {

nlohmann::json info_json() {
  nlohmann::json targets = nlohmann::json::array();
  for (const auto& t : kernels::simd_targets()) {
    targets.push_back(t.name);
  }
  nlohmann::json groups = nlohmann::json::array();
  for (const auto& g : rates::kAllGroups) {
    groups.push_back({{"name", g.name},
                      {"rate_hz", g.rate_hz},
                      {"period_ns", g.period_ns},
                      {"priority", g.priority},
                      {"deadline_ns", g.deadline_ns},
                      {"latency_ns", g.latency_ns}});
  }
  return {{"version", build::kVersion},
          {"git", build::kGitDescribe},
          {"build_type", build::kBuildType},
          {"sanitized", build::kSanitized},
          {"compiler", build::kCompiler},
          {"libraries", {{"opencv", build::kOpenCV}, {"eigen", build::kEigen}, {"highway", build::kHighway}}},
          {"simd", {{"targets", targets}, {"active", kernels::active_target()}}},
          {"rate_groups", groups},
          {"board_watchdog_ns", rates::kBoardWatchdog_ns},
          {"camera",
           {{"width_px", rates::kImageWidth_px},
            {"height_px", rates::kImageHeight_px},
            {"rate_hz", rates::kCameraRate_hz},
            {"latency_ns", rates::kCameraLatency_ns}}}};
}

void print_info_table(const nlohmann::json& j) {
  std::printf("%s\n\n", version_line().c_str());
  std::printf("libraries     OpenCV %s, Eigen %s, Highway %s\n", build::kOpenCV, build::kEigen, build::kHighway);
  std::printf("SIMD          active %s; compiled and supported:", j["simd"]["active"].get<std::string>().c_str());
  for (const auto& t : j["simd"]["targets"]) {
    std::printf(" %s", t.get<std::string>().c_str());
  }
  std::printf("\n\n%-8s %10s %12s %9s %13s %13s\n", "loop", "rate (Hz)", "period (us)", "priority", "deadline (us)",
              "delivery (us)");
  for (const auto& g : rates::kAllGroups) {
    std::printf("%-8.*s %10.1f %12.1f %9d %13.1f %13.1f\n", static_cast<int>(g.name.size()), g.name.data(), g.rate_hz,
                static_cast<double>(g.period_ns) * 1e-3, g.priority, static_cast<double>(g.deadline_ns) * 1e-3,
                static_cast<double>(g.latency_ns) * 1e-3);
  }
  std::printf("(delivery: virtual time's delay from a loop's release to its result, standing in for its work)\n");
  std::printf("\nboard watchdog %.1f ms, camera %dx%d at %.0f Hz (latency %.0f ms)\n",
              static_cast<double>(rates::kBoardWatchdog_ns) * 1e-6, rates::kImageWidth_px, rates::kImageHeight_px,
              rates::kCameraRate_hz, static_cast<double>(rates::kCameraLatency_ns) * 1e-6);
}

}  // namespace

Subcommand info_subcommand() {
  return {"info", "Show this build's version, SIMD targets and the rates table", [](CLI::App& sub) -> Action {
            auto json = std::make_shared<bool>(false);
            sub.add_flag("--json", *json, "Print one JSON object on stdout instead of the table");
            return [json] {
              const auto j = info_json();
              if (*json) {
                io::emit_json_object(j);
              } else {
                print_info_table(j);
              }
              return kExitOk;
            };
          }};
}

}  // namespace ts::app
