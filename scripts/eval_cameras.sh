#!/usr/bin/env bash
# The camera figures (docs/RESULTS.md, "Real cameras"): the lift protocol on the 30 protocol
# validation objects x 3 (scripts/eval_common.sh), both planners, under each camera model and
# hand-eye error, with the pipeline's corrections (the level-table correction, and the hand-eye
# calibration once at the start where there is a hand-eye error: the defaults), then without.
# Resumable: a condition whose results.json exists is skipped. Usage: bash scripts/eval_cameras.sh [OUT]
# ONLY="ideal dex ..." runs only the conditions named (two shells with halves use both cores).
set -uo pipefail
cd "$(dirname "$0")/.."
source scripts/eval_common.sh
OUT=${1:-runs/cameras}
mkdir -p "$OUT"
wanted() {   # NAME: not done yet, and named by ONLY (when set)
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $1 "* ]]; then return 1; fi
  if [ -f "$OUT/$1/results.json" ]; then echo "[cameras] $1: done already"; return 1; fi
}
run() {   # NAME ARGS...
  local name=$1; shift
  wanted "$name" || return 0
  echo "[cameras] $name: gpnet protocol $* ($(date -u +%H:%M))"
  .venv/bin/gpnet protocol "${PROTOCOL[@]}" --trials 3 --planner gpnet --planner antipodal "$@" \
    --out "$OUT/$name" > "$OUT/$name.log" 2>&1 || echo "[cameras] $name: failed (see $OUT/$name.log)"
  tail -n 3 "$OUT/$name.log"
}
# with the corrections (the defaults)
run ideal --camera ideal
run d435 --camera d435
run d435_3mm_05deg --camera d435 --extrinsic-error 0.003,0.5
run d435_10mm_1deg --camera d435 --extrinsic-error 0.01,1
run dex --camera dex
# d435 without a hand-eye error, calibrated all the same: the calibration's depth scale removes the
# preset's -1.9 % bias, as a cell calibrated once its camera is mounted would
run d435_calibrated --camera d435 --calibrate
# without: the level table only, then nothing
run d435_3mm_05deg_level_only --camera d435 --extrinsic-error 0.003,0.5 --no-calibrate
run d435_10mm_1deg_level_only --camera d435 --extrinsic-error 0.01,1 --no-calibrate
run d435_10mm_1deg_uncorrected --camera d435 --extrinsic-error 0.01,1 --no-calibrate --no-level-table
run dex_uncorrected --camera dex --no-level-table
run d435_uncorrected --camera d435 --no-level-table
# clutter: a pile of 5, 20 rounds, under d435 + 10 mm / 1 deg (calibrated, level table)
if wanted clutter_d435_10mm_1deg; then
  echo "[cameras] clutter_d435_10mm_1deg ($(date -u +%H:%M))"
  .venv/bin/gpnet clutter --scene pile --objects 5 --rounds 20 --camera d435 --extrinsic-error 0.01,1 \
    --out "$OUT/clutter_d435_10mm_1deg" > "$OUT/clutter_d435_10mm_1deg.log" 2>&1 || echo "[cameras] clutter failed"
  tail -n 8 "$OUT/clutter_d435_10mm_1deg.log"
fi
# over ROS: 10 of the validation objects x 3 (the ROS demo calibrates through ur5_executor)
if wanted demo_d435_10mm_1deg; then
  echo "[cameras] demo_d435_10mm_1deg ($(date -u +%H:%M))"
  .venv/bin/gpnet demo "${PROTOCOL[@]:0:20}" --trials 3 --camera d435 --extrinsic-error 0.01,1 \
    --out "$OUT/demo_d435_10mm_1deg" > "$OUT/demo_d435_10mm_1deg.log" 2>&1 || echo "[cameras] demo failed"
  tail -n 16 "$OUT/demo_d435_10mm_1deg.log"
fi
echo "[cameras] all done"
