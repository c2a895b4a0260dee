#!/usr/bin/env bash
# Sets up the dependencies, then builds and runs every test twice: the release build and the
# ASan + UBSan build (CMake presets `release` and `asan`); checks formatting; fuzzes the board
# protocol for 60 s. Exits non-zero if anything fails.
# Usage: scripts/test.sh            (from anywhere; builds in <repo>/build and <repo>/build-asan)
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup-deps.sh

jobs="$(nproc)"
for preset in release asan; do
  echo "== ${preset}: configure and build" >&2
  cmake --preset "${preset}" >/dev/null
  cmake --build --preset "${preset}" -j "${jobs}"
  echo "== ${preset}: ctest" >&2
  ctest --preset "${preset}" -j "${jobs}"
done
cmake --build --preset release --target format-check
# A bounded fuzzing run of the wire-protocol decoders and the board emulator (clang, libFuzzer).
scripts/fuzz.sh 60
