// Child processes for batch runs (the evaluation's trials, the perf profiling run): one program
// run to completion with its output in a log file.
#pragma once

#include <string>
#include <vector>

namespace ts::io {

/// Runs `program` with `args` (args[0] is the name it sees), stdin from /dev/null, stdout and
/// stderr to `log` (created or truncated), and waits for it. Returns its exit code, or 128 + the
/// signal that ended it. Throws InputError naming the program when it cannot be started.
[[nodiscard]] int run_process(const std::string& program, const std::vector<std::string>& args, const std::string& log);

/// This executable's path (/proc/self/exe), for running a sibling subcommand.
[[nodiscard]] std::string self_executable();

}  // namespace ts::io
