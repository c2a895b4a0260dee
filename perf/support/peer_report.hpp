// Benchmarks report ours against a peer measured in the same run (same process, same inputs).
// run_peer_benchmarks() runs the registered Google Benchmark cases, then prints a table of
// ours/peer ratios on stdout and, with --json FILE, writes the same as one JSON object.
#pragma once

#include <string>
#include <vector>

namespace ts::perf {

struct PeerPair {
  std::string label;  ///< row label, e.g. "bgr_to_gray 720x576"
  std::string ours;   ///< benchmark name of our implementation
  std::string peer;   ///< benchmark name of the peer (e.g. OpenCV)
  std::string peer_name;
};

/// Parses and removes `--json FILE` from argv, runs the benchmarks (console output on stderr) and
/// reports. Returns the process exit code.
int run_peer_benchmarks(int argc, char** argv, const std::string& suite, const std::vector<PeerPair>& pairs);

}  // namespace ts::perf
