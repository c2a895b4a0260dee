#include "peer_report.hpp"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "ts/kernels/dispatch.hpp"

namespace ts::perf {
namespace {

// Collects each run's time per iteration while the console reporter prints progress (stderr).
class CollectingReporter : public benchmark::ConsoleReporter {
 public:
  std::map<std::string, double> ns_per_iter;
  std::map<std::string, std::map<std::string, double>> counters;  // user counters (accuracy etc.)
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name != "median") {
        continue;
      }
      const std::string name = r.run_name.function_name;
      ns_per_iter[name] = r.GetAdjustedRealTime() * (1e9 / benchmark::GetTimeUnitMultiplier(r.time_unit));
      for (const auto& [key, c] : r.counters) counters[name][key] = c.value;
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

}  // namespace

int run_peer_benchmarks(int argc, char** argv, const std::string& suite, const std::vector<PeerPair>& pairs) {
  std::string json_path;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json" && i + 1 < argc) {
      json_path = argv[++i];
    } else if (a.rfind("--json=", 0) == 0) {
      json_path = a.substr(7);
    } else {
      args.push_back(argv[i]);
    }
  }
  // Repetitions of ours and the peer interleaved in random order by default, so that a machine
  // whose speed drifts during the run (a VM, a laptop throttling) slows both alike and the ratio holds.
  static char interleave[] = "--benchmark_enable_random_interleaving=true";
  const bool user_order = std::any_of(args.begin(), args.end(), [](const char* a) {
    return std::string(a).rfind("--benchmark_enable_random_interleaving", 0) == 0;
  });
  if (!user_order) {
    args.push_back(interleave);
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) {
    return 2;
  }
  CollectingReporter reporter;
  reporter.SetOutputStream(&std::cerr);
  reporter.SetErrorStream(&std::cerr);
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();

  nlohmann::json rows = nlohmann::json::array();
  std::printf("\n%s (SIMD target %s, single thread)\n", suite.c_str(), kernels::active_target().c_str());
  std::printf("%-32s %12s %12s %-16s %8s\n", "case", "ours (ms)", "peer (ms)", "peer", "speedup");
  for (const auto& p : pairs) {
    const auto o = reporter.ns_per_iter.find(p.ours);
    const auto q = reporter.ns_per_iter.find(p.peer);
    if (o == reporter.ns_per_iter.end() || q == reporter.ns_per_iter.end()) {
      continue;  // filtered out by --benchmark_filter
    }
    const double speedup = q->second / o->second;
    std::printf("%-32s %12.3f %12.3f %-16s %7.2fx\n", p.label.c_str(), o->second * 1e-6, q->second * 1e-6,
                p.peer_name.c_str(), speedup);
    nlohmann::json row{
        {"case", p.label}, {"ours_ns", o->second}, {"peer_ns", q->second}, {"peer", p.peer_name}, {"speedup", speedup}};
    for (const auto& [side, name] : {std::pair{"ours", p.ours}, std::pair{"peer", p.peer}}) {
      const auto c = reporter.counters.find(name);
      if (c == reporter.counters.end() || c->second.empty()) continue;
      row[std::string(side) + "_counters"] = c->second;
      std::printf("  %-6s", side);
      for (const auto& [key, v] : c->second) std::printf(" %s=%.4g", key.c_str(), v);
      std::printf("\n");
    }
    rows.push_back(std::move(row));
  }
  if (!json_path.empty()) {
    std::ofstream out(json_path);
    if (!out) {
      std::fprintf(stderr, "cannot write '%s'\n", json_path.c_str());
      return 1;
    }
    out << nlohmann::json{{"suite", suite}, {"simd_target", kernels::active_target()}, {"results", rows}}.dump(2)
        << '\n';
  }
  return 0;
}

}  // namespace ts::perf
