#!/usr/bin/env bash
# Installs the Debian 12 packages tissue-scan needs to build, test and benchmark.
# Idempotent and quiet: when everything is present it prints nothing and changes nothing.
# Usage (as root, or with sudo available): scripts/setup-deps.sh
set -euo pipefail

PACKAGES=(
  g++ cmake make git pkg-config
  libeigen3-dev libopencv-dev libopencv-contrib-dev libhwy-dev
  catch2 libbenchmark-dev libcli11-dev nlohmann-json3-dev
  clang-format clang-14 clang-tidy-14 libfuzzer-14-dev libclang-rt-14-dev
  rt-tests
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
  else
    echo "setup-deps: missing packages (${missing[*]}) and not root; run as root or install sudo" >&2
    exit 1
  fi
fi

echo "setup-deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq >/dev/null
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup-deps: done" >&2
