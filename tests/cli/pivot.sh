#!/usr/bin/env bash
# Command-line tests of the pivot calibration watched through a stereo source.   pivot.sh EXE CASE OUTDIR
#   record   the mock rocks the probe and records the pairs it watched (the fixture of the cases below)
#   live     `calibrate pivot --stereo record:FILE`: the recording stands in for the endoscope watching a
#            hand; no truth is reported; its contact point agrees with the mock's within 0.05 mm (both
#            are within 0.05 mm of the bench probe's); the probe file it writes is read by the scan
#   short    the source ends before --poses are taken: the counts named, exit 1, no probe file, and the
#            run's own recording closed and readable (every pair it read)
#   interrupt  SIGINT (Ctrl-C) mid-collection: the poses taken so far are solved (exit 0, the JSON says
#            interrupted), within 0.05 mm of the mock's contact point
#   residual a residual above --max-rms-mm: refused, the residual named, no probe file
set -euo pipefail
EXE="$1"; CASE="$2"; OUT="$3"
DIR="$(dirname "$OUT")/pivot_fixture"
REC="$DIR/pivot.tsrec"
mkdir -p "$OUT" "$DIR"
fail() { echo "pivot.sh $CASE: $*" >&2; exit 1; }
# The n-th number (1-based) of a JSON array field, e.g. arr contact_point_mm 2 FILE.
arr() { grep -o "\"$1\":\[[^]]*\]" "$3" | head -1 | sed 's/.*\[//; s/\]//' | cut -d, -f"$2"; }
field() { grep -o "\"$1\":[^,}]*" "$2" | head -1 | cut -d: -f2; }
case "$CASE" in
  record)
    rm -f "$REC"
    "$EXE" calibrate pivot --poses 40 --seed 4 --record "$REC" --json >"$DIR/mock.json" 2>"$OUT/mock.err" ||
      fail "mock exited $?: $(cat "$OUT/mock.err")"
    [[ -s "$REC" ]] || fail "no recording"
    [[ "$(field recording "$DIR/mock.json")" == "\"$REC\"" ]] || fail "$(cat "$DIR/mock.json")"
    ;;
  live)
    rm -f "$OUT/probe.yaml" "$OUT/pivot.png"
    "$EXE" calibrate pivot --stereo "record:$REC" --poses 12 -o "$OUT/probe.yaml" --snapshot "$OUT/pivot.png" --json \
      >"$OUT/live.json" 2>"$OUT/live.err" || fail "live exited $?: $(cat "$OUT/live.err")"
    [[ "$(field contact_error_mm "$OUT/live.json")" == null ]] || fail "a truth without a simulator: $(cat "$OUT/live.json")"
    [[ "$(field kept "$OUT/live.json")" == 12 ]] || fail "$(cat "$OUT/live.json")"
    for k in 1 2 3; do
      a=$(arr contact_point_mm $k "$OUT/live.json"); b=$(arr contact_point_mm $k "$DIR/mock.json")
      awk -v a="$a" -v b="$b" 'BEGIN { d = a - b; exit !(d < 0.05 && d > -0.05) }' ||
        fail "contact point coordinate $k: live $a mm, mock $b mm"
    done
    awk -v t="$(field turned_deg "$OUT/live.json")" 'BEGIN { exit !(t > 10) }' || fail "turned: $(cat "$OUT/live.json")"
    grep -q "contact_source: pivot" "$OUT/probe.yaml" || fail "no probe file: $(ls "$OUT")"
    # The snapshot: a PNG of the camera's size (the IHDR's width and height, 720 x 576).
    [[ "$(head -c 8 "$OUT/pivot.png" | od -An -tx1 | tr -d ' \n')" == 89504e470d0a1a0a ]] || fail "no PNG snapshot"
    [[ "$(od -An -tu1 -j16 -N8 "$OUT/pivot.png" | tr -s ' ')" == " 0 0 2 208 0 0 2 64" ]] || fail "snapshot size"
    # The scan reads the file at start-up (1 s of scan: it says so, then ends before contact).
    "$EXE" scan --task hold --seconds 1 --seed 4 --probe "$OUT/probe.yaml" >"$OUT/scan.out" 2>"$OUT/scan.err" || true
    grep -q "the probe never reached contact" "$OUT/scan.err" || fail "the 1 s scan: $(tail -3 "$OUT/scan.err")"
    grep -q "its contact point 0\.0[0-4][0-9]* mm from the bench probe's" "$OUT/scan.err" ||
      fail "the scan did not take the file: $(grep probe "$OUT/scan.err")"
    ;;
  short)
    rm -f "$OUT/probe.yaml" "$OUT/short.tsrec"
    if "$EXE" calibrate pivot --stereo "record:$REC" --poses 60 --record "$OUT/short.tsrec" -o "$OUT/probe.yaml" \
      >"$OUT/short.out" 2>"$OUT/short.err"; then
      fail "60 poses from 40 pairs succeeded"
    fi
    grep -q "end of the recording after 40 pairs (the marker in 40) with [34][0-9] of 60 poses taken" \
      "$OUT/short.err" || fail "$(cat "$OUT/short.err")"
    [[ ! -e "$OUT/probe.yaml" ]] || fail "a probe file was written"
    "$EXE" cloud --stereo "record:$OUT/short.tsrec" --frame 39 -o "$OUT/last.ply" >"$OUT/cloud.out" 2>"$OUT/cloud.err" ||
      fail "the run's recording does not hold its 40 pairs: $(cat "$OUT/cloud.err")"
    ;;
  interrupt)
    "$EXE" calibrate pivot --stereo "record:$REC" --poses 60 --json >"$OUT/int.json" 2>"$OUT/int.err" &
    pid=$!
    # The progress line after one second of pairs (25 of the 40): then Ctrl-C.
    for _ in $(seq 1 1500); do
      grep -q "calibrate pivot: [0-9]* pairs" "$OUT/int.err" && break
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.02
    done
    kill -INT "$pid" 2>/dev/null || fail "the collection ended before the interrupt: $(cat "$OUT/int.err")"
    wait "$pid" || fail "interrupted collection exited $?: $(cat "$OUT/int.err")"
    grep -q "interrupted: solving the [0-9]* poses taken (of 60)" "$OUT/int.err" || fail "$(cat "$OUT/int.err")"
    [[ "$(field interrupted "$OUT/int.json")" == true ]] || fail "$(cat "$OUT/int.json")"
    (( $(field kept "$OUT/int.json") >= 6 )) || fail "$(cat "$OUT/int.json")"
    for k in 1 2 3; do
      a=$(arr contact_point_mm $k "$OUT/int.json"); b=$(arr contact_point_mm $k "$DIR/mock.json")
      awk -v a="$a" -v b="$b" 'BEGIN { d = a - b; exit !(d < 0.05 && d > -0.05) }' ||
        fail "contact point coordinate $k: interrupted $a mm, mock $b mm"
    done
    ;;
  residual)
    rm -f "$OUT/probe.yaml"
    if "$EXE" calibrate pivot --stereo "record:$REC" --poses 12 --max-rms-mm 0.001 -o "$OUT/probe.yaml" \
      >"$OUT/res.out" 2>"$OUT/res.err"; then
      fail "a residual above --max-rms-mm was accepted"
    fi
    grep -q "residual 0\.0[0-9]* mm RMS over 12 poses, above --max-rms-mm 0.001.*no probe file written" "$OUT/res.err" ||
      fail "$(cat "$OUT/res.err")"
    [[ ! -e "$OUT/probe.yaml" ]] || fail "a probe file was written"
    ;;
  *) fail "unknown case" ;;
esac
