#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan + fuzzer) in build-fuzz/ and runs each for
# a bounded time (default 60 s) on the committed corpus (tests/data/fuzz). A crash, leak or UB
# report fails the run; the input is left in build-fuzz/artifacts/ - add it to tests/data/fuzz/codec
# as crash_<what> so it stays a regression test.
# Usage: scripts/fuzz.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"

scripts/setup-deps.sh
CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTS_SANITIZE=ON \
  -DTS_BUILD_FUZZ=ON -DTS_BUILD_PERF=OFF >/dev/null
cmake --build build-fuzz -j "$(nproc)" --target fuzz_codec
mkdir -p build-fuzz/artifacts build-fuzz/corpus/codec
echo "== fuzz_codec for ${seconds} s" >&2
build-fuzz/bin/fuzz_codec -max_total_time="${seconds}" -rss_limit_mb=2048 -print_final_stats=1 \
  -artifact_prefix=build-fuzz/artifacts/ build-fuzz/corpus/codec tests/data/fuzz/codec 2>&1 | tail -n 25
