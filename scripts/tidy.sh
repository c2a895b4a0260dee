#!/usr/bin/env bash
# Runs clang-tidy (the checks in .clang-tidy, every finding an error) on the project's sources with
# the release build's compile_commands.json, one process per core. Exits non-zero on any finding.
# The analyzer takes 5-20 s per translation unit: the whole tree (157 files) took 18 minutes on
# 2 cores (2026-12-25), so it is a developer's check before a commit, not a CI stage.
# tests/.clang-tidy relaxes two checks for test code, perf/.clang-tidy one for the benchmarks.
# Usage: scripts/tidy.sh                 every .cpp of the tree (the fuzzers aside)
#        scripts/tidy.sh --changed [REV] the .cpp files changed since REV (default HEAD), committed or not
#        scripts/tidy.sh FILE...         these files
set -euo pipefail
cd "$(dirname "$0")/.."

tidy="$(command -v clang-tidy-14 || command -v clang-tidy || true)"
if [ -z "${tidy}" ]; then
  echo "tidy: clang-tidy not found: run scripts/setup-deps.sh (it installs clang-tidy-14)" >&2
  exit 1
fi

files=()
if [ $# -eq 0 ]; then
  mapfile -t files < <(git ls-files 'apps/*.cpp' 'control/*.cpp' 'firmware_bridge/*.cpp' 'hal/*.cpp' 'io/*.cpp' \
    'kernels/*.cpp' 'tests/*.cpp' 'perf/*.cpp' | grep -v '^tests/fuzz/fuzz_')  # the fuzzers build with clang only
elif [ "$1" = "--changed" ]; then
  rev="${2:-HEAD}"
  if ! git rev-parse --verify -q "${rev}^{commit}" >/dev/null; then
    echo "tidy: --changed ${rev}: not a commit (give a branch, tag or hash)" >&2
    exit 2
  fi
  mapfile -t files < <( (git diff --name-only --diff-filter=d "${rev}" -- '*.cpp'; git ls-files --others \
    --exclude-standard -- '*.cpp') | sort -u)
else
  files=("$@")
fi
for f in "${files[@]}"; do
  if [ ! -f "${f}" ]; then
    echo "tidy: ${f}: no such file" >&2
    exit 2
  fi
done
if [ ${#files[@]} -eq 0 ]; then
  echo "tidy: no .cpp files to check" >&2
  exit 0
fi

if [ ! -f build/compile_commands.json ]; then
  echo "tidy: configuring the release preset for build/compile_commands.json" >&2
  cmake --preset release >/dev/null
fi

logs="$(mktemp -d)"
trap 'rm -rf "${logs}"' EXIT
echo "tidy: ${#files[@]} file(s), $(nproc) at a time" >&2
export tidy logs
printf '%s\n' "${files[@]}" | xargs -P "$(nproc)" -I{} bash -c '
  log="${logs}/$(echo "{}" | tr / _).log"
  if "${tidy}" -p build --quiet "{}" >"${log}" 2>&1; then
    echo "  ok      {}" >&2
  else
    echo "  FAILED  {}" >&2
    touch "${log}.failed"
  fi' || true
failed=$(find "${logs}" -name '*.failed' | wc -l)
if [ "${failed}" -ne 0 ]; then
  # The findings of the failed units, each once (a header's finding shows in every unit including it).
  cat "${logs}"/*.log | grep -E '^[^ ].*: (error|warning): ' | sort -u >&2 || true
  echo "tidy: ${failed} of ${#files[@]} file(s) have findings (above)" >&2
  exit 1
fi
echo "tidy: ${#files[@]} file(s) clean" >&2
