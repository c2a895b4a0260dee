#!/usr/bin/env bash
# Command-line tests of recording and replay.   record.sh EXE CASE OUTDIR
#   record     `scan --record` writes a recording (the fixture of the cases below) and its JSON says so
#   replay     `replay --json` reruns the vision pipeline: bit-identical (max_pose_difference_mm 0)
#   cut        the recording cut in the middle of a chunk replays up to its last complete chunk
#   killed     a scan killed (SIGKILL) mid-run leaves a recording without index that replays
#   reference  replayed with the reference kernels (TS_KERNELS=reference) the float kernels round
#              differently: the replay finds the differences and exits 1 (the comparison can fail)
#   corrupt    one byte flipped inside a chunk: a clear CRC error naming the chunk, exit 1
#   cloud      the recording as a stereo source: `cloud --stereo record:FILE --frame 5` (its own camera)
#   rescan     `scan --stereo record:FILE` with the recording's options re-scans it offline: the same
#              figures as the recorded run; another seed, other delivery latencies or --no-mc are
#              refused, naming both
#   capture    `capture` from the recording (pairs and ultrasound) into image sequences, and those
#              read back as an images: source; the PNGs are the recorded pixels
#   live       a live scan's dry run: `scan --ultrasound` with the recording standing in for the
#              endoscope and the ultrasound machine, the hand-eye calibration from its file, and a
#              real-time board emulator (placed where the probe was picked up) for the arm: the loops
#              run on the wall clock, the marker is seen, the frames are read, no truth is reported;
#              the recorded images do not follow this arm, so the probe never reaches contact (exit 1);
#              the live run's own recording (--record) replays bit-identically
set -euo pipefail
EXE="$1"; CASE="$2"; OUT="$3"
DIR="$(dirname "$OUT")/record_fixture"
REC="$DIR/scan.tsrec"
mkdir -p "$OUT" "$DIR"
fail() { echo "record.sh $CASE: $*" >&2; exit 1; }
field() { grep -o "\"$1\":[^,}]*" "$2" | head -1 | cut -d: -f2; }
case "$CASE" in
  record)
    rm -f "$REC"
    "$EXE" scan --task hold --seconds 4 --seed 3 --record "$REC" --json "$DIR/scan.json" >"$OUT/scan.out" 2>"$OUT/scan.err" ||
      fail "scan exited $?: $(tail -3 "$OUT/scan.err")"
    grep -q "recorded: $REC" "$OUT/scan.out" || fail "no 'recorded:' line: $(cat "$OUT/scan.out")"
    grep -q '"records": [1-9]' "$DIR/scan.json" || fail "the JSON has no recording object"
    ;;
  replay)
    "$EXE" replay "$REC" --json >"$OUT/replay.json" 2>"$OUT/replay.err" || fail "replay exited $?: $(cat "$OUT/replay.err")"
    [[ "$(field identical "$OUT/replay.json")" == true ]] || fail "not identical: $(cat "$OUT/replay.json")"
    [[ "$(field max_pose_difference_mm "$OUT/replay.json")" == 0.0 ]] || fail "$(cat "$OUT/replay.json")"
    (( $(field frames "$OUT/replay.json") >= 90 )) || fail "too few frames: $(cat "$OUT/replay.json")"
    (( $(field tissue_estimates "$OUT/replay.json") >= 30 )) || fail "too few tissue estimates"
    (( $(field marker_estimates "$OUT/replay.json") >= 90 )) || fail "too few marker estimates"
    [[ "$(field recovered "$OUT/replay.json")" == false ]] || fail "a closed recording was recovered"
    ;;
  cut)
    cp "$REC" "$OUT/cut.tsrec"
    size=$(stat -c %s "$OUT/cut.tsrec")
    truncate -s $((size * 6 / 10)) "$OUT/cut.tsrec"
    "$EXE" replay "$OUT/cut.tsrec" --json >"$OUT/replay.json" 2>"$OUT/replay.err" || fail "replay exited $?: $(cat "$OUT/replay.err")"
    [[ "$(field recovered "$OUT/replay.json")" == true ]] || fail "not recovered: $(cat "$OUT/replay.json")"
    (( $(field lost_bytes "$OUT/replay.json") > 0 )) || fail "no bytes lost in a cut chunk"
    [[ "$(field identical "$OUT/replay.json")" == true ]] || fail "not identical: $(cat "$OUT/replay.json")"
    frames=$(field frames "$OUT/replay.json")
    (( frames > 20 && frames < 90 )) || fail "$frames frames from 60 % of the file"
    grep -q "no index" "$OUT/replay.err" || fail "the recovery is not reported: $(cat "$OUT/replay.err")"
    rm -f "$OUT/cut.tsrec"
    ;;
  killed)
    rm -f "$OUT/killed.tsrec"
    "$EXE" scan --task hold --seconds 30 --seed 3 --record "$OUT/killed.tsrec" >"$OUT/scan.out" 2>"$OUT/scan.err" &
    pid=$!
    for _ in $(seq 600); do
      [[ -f "$OUT/killed.tsrec" ]] && (( $(stat -c %s "$OUT/killed.tsrec") > 60000000 )) && break
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -9 "$pid" 2>/dev/null || fail "the scan ended before it was killed: $(tail -3 "$OUT/scan.err")"
    wait "$pid" 2>/dev/null || true
    "$EXE" replay "$OUT/killed.tsrec" --json >"$OUT/replay.json" 2>"$OUT/replay.err" || fail "replay exited $?: $(cat "$OUT/replay.err")"
    [[ "$(field recovered "$OUT/replay.json")" == true ]] || fail "not recovered: $(cat "$OUT/replay.json")"
    [[ "$(field identical "$OUT/replay.json")" == true ]] || fail "not identical: $(cat "$OUT/replay.json")"
    (( $(field frames "$OUT/replay.json") > 20 )) || fail "too few frames: $(cat "$OUT/replay.json")"
    rm -f "$OUT/killed.tsrec"
    ;;
  reference)
    set +e
    TS_KERNELS=reference "$EXE" replay "$REC" --json >"$OUT/replay.json" 2>"$OUT/replay.err"
    rc=$?
    set -e
    [[ $rc == 1 ]] || fail "exit $rc, expected 1: $(cat "$OUT/replay.json")"
    [[ "$(field identical "$OUT/replay.json")" == false ]] || fail "identical with the reference kernels?"
    grep -q "differ from the recorded ones" "$OUT/replay.err" || fail "$(cat "$OUT/replay.err")"
    ;;
  corrupt)
    cp "$REC" "$OUT/corrupt.tsrec"
    size=$(stat -c %s "$OUT/corrupt.tsrec")
    printf '\x5a' | dd of="$OUT/corrupt.tsrec" bs=1 seek=$((size / 2)) conv=notrunc status=none
    set +e
    "$EXE" replay "$OUT/corrupt.tsrec" >"$OUT/replay.out" 2>"$OUT/replay.err"
    rc=$?
    set -e
    [[ $rc == 1 ]] || fail "exit $rc, expected 1"
    grep -q "corrupt.tsrec': chunk [0-9]* at byte [0-9]*: the CRC does not match" "$OUT/replay.err" || fail "$(cat "$OUT/replay.err")"
    rm -f "$OUT/corrupt.tsrec"
    ;;
  cloud)
    "$EXE" cloud --stereo "record:$REC" --frame 5 -o "$OUT/frame5.ply" --json >"$OUT/cloud.json" 2>"$OUT/cloud.err" ||
      fail "cloud exited $?: $(cat "$OUT/cloud.err")"
    grep -q '"median_depth_mm":[5-8][0-9]\.' "$OUT/cloud.json" || fail "$(cat "$OUT/cloud.json")"
    grep -q "pair 5 (720x576, rectified)" "$OUT/cloud.err" || fail "$(cat "$OUT/cloud.err")"
    ;;
  rescan)
    "$EXE" scan --task hold --seconds 4 --seed 3 --stereo "record:$REC" --json "$OUT/rescan.json" >"$OUT/scan.out" \
      2>"$OUT/scan.err" || fail "the re-scan exited $?: $(tail -3 "$OUT/scan.err")"
    figures() { grep -E '"mean"|"std"|"ncc_mean"|"contact_time_s"' "$1"; }
    [[ -n "$(figures "$DIR/scan.json")" ]] || fail "no figures in the recorded run's JSON"
    diff <(figures "$DIR/scan.json") <(figures "$OUT/rescan.json") >"$OUT/diff.txt" || fail "the figures differ: $(cat "$OUT/diff.txt")"
    set +e
    "$EXE" scan --task hold --seconds 4 --seed 4 --stereo "record:$REC" >/dev/null 2>"$OUT/seed.err"
    rc=$?
    set -e
    [[ $rc == 1 ]] || fail "another seed: exit $rc"
    grep -q "is a recording of seed 3.*this scan is seed 4" "$OUT/seed.err" || fail "$(cat "$OUT/seed.err")"
    # Other delivery latencies, or compensation off, would move the probe otherwise than its images show.
    set +e
    "$EXE" scan --task hold --seconds 4 --seed 3 --tissue-latency-ms 10 --stereo "record:$REC" >/dev/null 2>"$OUT/lat.err"
    rc=$?
    "$EXE" scan --task hold --seconds 4 --seed 3 --no-mc --stereo "record:$REC" >/dev/null 2>"$OUT/mc.err"
    rc_mc=$?
    set -e
    [[ $rc == 1 ]] || fail "other latencies: exit $rc"
    grep -q "recorded with delivery latencies probe 5 ms, tissue 30 ms; this scan runs with probe 5 ms, tissue 10 ms" \
      "$OUT/lat.err" || fail "$(cat "$OUT/lat.err")"
    [[ $rc_mc == 1 ]] || fail "--no-mc: exit $rc_mc"
    grep -q "recorded with motion compensation; this scan has --no-mc" "$OUT/mc.err" || fail "$(cat "$OUT/mc.err")"
    ;;
  capture)
    rm -rf "$OUT/seq" "$OUT/seq2"
    "$EXE" capture --stereo "record:$REC" --ultrasound "record:$REC" --crop 0,0,200x300 --frames 6 -o "$OUT/seq" --json \
      >"$OUT/capture.json" 2>"$OUT/capture.err" || fail "capture exited $?: $(cat "$OUT/capture.err")"
    grep -q '"stereo":{"dropped":0,[^}]*"frames":6' "$OUT/capture.json" || fail "$(cat "$OUT/capture.json")"
    grep -q '"ultrasound":{"dropped":0,[^}]*"frames":6' "$OUT/capture.json" || fail "$(cat "$OUT/capture.json")"
    [[ -f "$OUT/seq/left_0005.png" && -f "$OUT/seq/right_0005.png" && -f "$OUT/seq/us_0005.png" ]] || fail "missing images"
    [[ $(wc -l <"$OUT/seq/frames.csv") == 13 ]] || fail "frames.csv: $(cat "$OUT/seq/frames.csv")"
    "$EXE" capture --stereo "images:$OUT/seq/left_%04d.png,$OUT/seq/right_%04d.png" --frames 10 -o "$OUT/seq2" --json \
      >"$OUT/capture2.json" 2>/dev/null || fail "capture from images failed"
    grep -q '"frames":6' "$OUT/capture2.json" && grep -q 'end of the sequence at 6' "$OUT/capture2.json" || fail "$(cat "$OUT/capture2.json")"
    cmp -s "$OUT/seq/left_0003.png" "$OUT/seq2/left_0003.png" || fail "the images changed on the way"
    rm -rf "$OUT/seq" "$OUT/seq2"
    ;;
  live)
    "$EXE" calibrate hand-eye --hal mock --seed 3 -o "$OUT/he.yaml" >/dev/null 2>"$OUT/he.err" ||
      fail "calibrate exited $?: $(cat "$OUT/he.err")"
    "$EXE" plan --image "$(dirname "$0")/../data/tracking/surgt_labelling_invivo/left_0000.png" --points "330,290 390,290" \
      --task hold -o "$OUT/plan.yaml" >/dev/null 2>&1 || fail "plan failed"
    # shellcheck source=emulator.sh
    source "$(dirname "$0")/emulator.sh"
    start_emulator "$OUT" 1 --seconds 120 --seed 3 --place 0,0,0.12,0,0,0
    set +e
    "$EXE" scan --hal qla --port "$SPEC" --stereo "record:$REC" --ultrasound "record:$REC" \
      --hand-eye "$OUT/he.yaml" --plan "$OUT/plan.yaml" --seconds 3 --json "$OUT/live.json" --record "$OUT/live.tsrec" \
      >"$OUT/scan.out" 2>"$OUT/scan.err"
    rc=$?
    set -e
    # A host stall that starves the boards faults the arm safely, as on the robot: that is the
    # host's, and says nothing about the live path; anything else must be the expected ending.
    grep -q "hand-eye calibration from $OUT/he.yaml (shah+kinematic, 15 poses" "$OUT/scan.err" || fail "$(head -3 "$OUT/scan.err")"
    [[ $rc == 1 ]] || fail "exit $rc: $(tail -3 "$OUT/scan.err")"
    # The live run's recording replays bit-identically, whatever stopped the run.
    "$EXE" replay "$OUT/live.tsrec" --json >"$OUT/replay.json" 2>"$OUT/replay.err" || fail "replay: $(tail -3 "$OUT/replay.err")"
    [[ "$(field identical "$OUT/replay.json")" == true ]] || fail "the live recording does not replay: $(cat "$OUT/replay.json")"
    (( $(field frames "$OUT/replay.json") >= 1 )) || fail "no frames recorded: $(cat "$OUT/replay.json")"
    if grep -qE "(arm fault|arm start-up failed): (no fresh data|board [0-9]+: watchdog)" "$OUT/scan.err"; then
      echo "record.sh live: the arm faulted on a host stall (safe state reached): $(grep -E 'arm (fault|start-up)' "$OUT/scan.err" | tail -1)"
      grep -q "amplifiers off\|arm start-up failed" "$OUT/scan.err" || fail "no safe state reported: $(tail -3 "$OUT/scan.err")"
      exit 0
    fi
    grep -q "the probe never reached contact" "$OUT/scan.err" || fail "$(tail -3 "$OUT/scan.err")"
    grep -q "live: no ground truth here" "$OUT/scan.out" || fail "$(cat "$OUT/scan.out")"
    python3 - "$OUT/live.json" <<'PY' || fail "JSON: $(cat "$OUT/live.json")"
import json, sys
d = json.load(open(sys.argv[1]))
assert d["motion"] == "live" and d["loops"]["mode"] == "realtime", d["motion"]
assert d["live"]["ultrasound"].startswith("record:") and d["live"]["ultrasound_size"] == [200, 400], d["live"]
assert d["tracking"]["translation_error_mm"]["mean"] is None and d["placement"]["translation_error_mm"]["mean"] is None
assert d["hand_eye"]["method"] == "shah+kinematic" and d["hand_eye"]["file"].endswith("he.yaml"), d["hand_eye"]
# 3 s at 25 Hz is 75 pairs; a sanitizer build's probe loop runs slower, so: the loops ran, and the
# marker was found on (nearly) every pair they took.
live = d["live"]
assert live["camera_pairs"] >= 20 and live["ultrasound_frames"] >= 20, live
assert d["loops"]["marker_misses"] * 4 <= live["camera_pairs"] and d["stop_reason"] == "", d["loops"]
PY
    ;;
  *) echo "record.sh: unknown case $CASE" >&2; exit 2 ;;
esac
