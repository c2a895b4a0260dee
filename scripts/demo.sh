#!/usr/bin/env bash
# Sets up the dependencies, builds the release binaries and runs the project's main job: an
# autonomous ultrasound scan on the simulated bench under free-form tissue motion (the three loops,
# the vision pipeline on the rendered stereo endoscope, the simulated PSM and ultrasound probe),
# printing the results table. Outputs (results JSON, a view and an ultrasound frame per second, and
# the report: build/demo/report/index.html with the plots) in build/demo/ (or $TS_DEMO_OUT). Extra arguments go to `tissue-scan scan` (e.g. --task hold --no-mc).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
out="${TS_DEMO_OUT:-build/demo}"
mkdir -p "$out"
build/bin/tissue-scan info
echo
build/bin/tissue-scan scan --motion free-form --json "$out/scan.json" -o "$out/scan" --report "$out/report" "$@"
echo "outputs in $out/"
