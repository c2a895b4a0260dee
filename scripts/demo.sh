#!/usr/bin/env bash
# Sets up the dependencies, builds the release binaries and runs the project's main job.
# Until the autonomous scan on the simulated bench lands, that is the most complete end-to-end run
# the project has: this build on this CPU; the reconstruction module of the paper on the real
# in-vivo stereo frame (calibration -> rectification -> ELAS -> point cloud with normals); the tissue
# tracking module on the simulated bench (ELAS -> five-part tracker, an instrument sweeping across,
# scored against the true tissue motion); the hand-eye calibration on the simulated bench (rendered
# marker -> own detector -> Shah); then the stereo and tracking benchmarks against OpenCV.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
out="${TS_DEMO_OUT:-build/demo}"
mkdir -p "$out"
data=tests/data/tracking/surgt_labelling_invivo
build/bin/tissue-scan info
echo
build/bin/tissue-scan cloud "$data/left_0000.png" "$data/right_0000.png" \
  --calib "$data/calibration_720x576.yaml" -o "$out/invivo_0000.ply"
build/bin/tissue-scan disparity tests/data/stereo/cones/imL.png tests/data/stereo/cones/imR.png \
  -o "$out/cones.pfm" --max-disparity 59 --repeat 5 2>/dev/null
echo
build/bin/tissue-scan sim track --motion free-form --seconds 6 --occlude --every 5 -o "$out/sim_track" 2>/dev/null
echo
build/bin/tissue-scan calibrate hand-eye --hal mock --poses 15 --trials 3 -o "$out/hand_eye.yaml" 2>/dev/null
echo
build/bin/bench_stereo --benchmark_min_time=0.3 --json "$out/bench_stereo.json" 2>/dev/null
build/bin/bench_tracking --json "$out/bench_tracking.json" 2>/dev/null
echo "outputs in $out/"
