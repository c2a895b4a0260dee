#!/usr/bin/env bash
# Sets up the dependencies, builds the release binaries and runs the project's main job.
# Today that is the most complete end-to-end run the project has: the build's self-description
# (SIMD dispatch on this CPU, the rates table) and the colour kernel measured against OpenCV on a
# real endoscope frame. It becomes the autonomous scan on the simulated bench when that lands.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
build/bin/tissue-scan info
build/bin/bench_color --benchmark_min_time=0.2
