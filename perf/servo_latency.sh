#!/usr/bin/env bash
# The servo loop's wake-up jitter against the machine's own: cyclictest (rt-tests) at the servo
# period and SCHED_FIFO priority, then `tissue-scan servo-bench`, in the same run; prints both and
# their ratio per percentile, and with --json FILE writes the same as one JSON object.
#   perf/servo_latency.sh [SECONDS] [--json FILE]      (BUILD=build by default; needs root or rtprio)
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=10
JSON=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --json) JSON="${2:?--json needs a file}"; shift 2 ;;
    *) SECS="$1"; shift ;;
  esac
done
BIN="${BUILD:-build}/bin/tissue-scan"
[[ -x "$BIN" ]] || { echo "servo_latency: $BIN not found: build first (cmake --preset release && cmake --build build)" >&2; exit 1; }
command -v cyclictest >/dev/null || { echo "servo_latency: cyclictest not found: apt-get install rt-tests (scripts/setup-deps.sh does)" >&2; exit 1; }

HIST="$(mktemp)"
trap 'rm -f "$HIST"' EXIT
echo "servo_latency: cyclictest -m -q -p80 -i667 -D${SECS} (bare wake-up latency)" >&2
cyclictest -m -q -p80 -i667 -D"${SECS}" -h10000 --histfile="$HIST" >/dev/null 2>&1 || {
  echo "servo_latency: cyclictest failed (needs root or rtprio for SCHED_FIFO 80)" >&2; exit 1; }
# p50, p99, p99.9 from the histogram (us, one line per microsecond), max from its summary.
read -r C50 C99 C999 < <(grep -v '^#' "$HIST" | awk '$2 > 0 { lat[n] = $1 + 0; cnt[n] = $2 + 0; total += $2; n++ }
  END { q[0] = 0.5; q[1] = 0.99; q[2] = 0.999; s = 0; k = 0;
        for (i = 0; i < n && k < 3; i++) { s += cnt[i]; while (k < 3 && s >= q[k] * total) { out[k] = lat[i]; k++ } }
        print out[0] + 0, out[1] + 0, out[2] + 0 }')
CMAX=$(grep '^# Max Latencies' "$HIST" | head -1 | awk '{print $4 + 0}')

echo "servo_latency: tissue-scan servo-bench --seconds ${SECS} (wake-up minus deadline, with the servo work)" >&2
SB="$("$BIN" servo-bench --seconds "$SECS" --json 2>/dev/null)"
jit="$(printf '%s' "$SB" | sed -E 's/.*"jitter_us":\{([^}]*)\}.*/\1/')"
field() { printf '%s' "$jit" | sed -E "s/.*\"$1\":([0-9.]+).*/\1/"; }
S50=$(field p50); S99=$(field p99); S999=$(field p999); SMAX=$(field max)
MISSED=$(printf '%s' "$SB" | sed -E 's/.*"missed":([0-9]+).*/\1/')
CYCLES=$(printf '%s' "$SB" | sed -E 's/.*"cycles":([0-9]+).*/\1/')

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b > 0) printf "%.2f", a / b; else print "n/a" }'; }
printf '\n%-44s %9s %9s %9s %9s\n' "wake-up latency at 1.5 kHz (us)" p50 p99 p99.9 max
printf '%-44s %9s %9s %9s %9s\n' "cyclictest (SCHED_FIFO 80, 667 us)" "$C50" "$C99" "$C999" "$CMAX"
printf '%-44s %9s %9s %9s %9s\n' "servo-bench (missed ${MISSED} of $((CYCLES + MISSED)))" "$S50" "$S99" "$S999" "$SMAX"
printf '%-44s %9s %9s %9s %9s\n' "ratio servo-bench / cyclictest" "$(ratio "$S50" "$C50")" "$(ratio "$S99" "$C99")" \
  "$(ratio "$S999" "$C999")" "$(ratio "$SMAX" "$CMAX")"
if [[ -n "$JSON" ]]; then
  printf '{"suite":"servo_latency","seconds":%s,"cyclictest_us":{"p50":%s,"p99":%s,"p999":%s,"max":%s},"servo_bench_us":{"p50":%s,"p99":%s,"p999":%s,"max":%s},"servo_bench_missed":%s,"servo_bench_cycles":%s}\n' \
    "$SECS" "$C50" "$C99" "$C999" "$CMAX" "$S50" "$S99" "$S999" "$SMAX" "$MISSED" "$CYCLES" > "$JSON"
  echo "servo_latency: wrote $JSON" >&2
fi
