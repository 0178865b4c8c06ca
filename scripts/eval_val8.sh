#!/usr/bin/env bash
# The validation set that decides (docs/RESULTS.md, "Validation set"): the 180 validation objects
# of the committed labels (labels/gpnet_v2 split val: random_urdfs 300-399, 64 procedural-family
# and 16 category objects; never the reserved range, never the test split) x 8 views, fixed by
# seed and cached under data/objects/gpnet_v2/views/, simulated success@10%.
# One run per planner, so that each model is evaluated once and paired later with any other
# (`gpnet compare OUT/a/results.json:a OUT/b/results.json:b`: paired 95 % intervals, resolution).
# Usage: bash scripts/eval_val8.sh OUT NAME [CAMERA]
#   NAME: a planner (antipodal, gpnet = the shipped model) or NAME=CHECKPOINT;
#   CAMERA: a camera preset for the views (docs/CAMERAS.md; default the noise-free cell camera).
#   CONTACTS=N (environment): the contact points a NAME=CHECKPOINT model samples per cloud (its
#   own config's otherwise), e.g. CONTACTS=64 bash scripts/eval_val8.sh runs/val8 gpnet_c64=models/gpnet.pt
#   VIEWS=N (environment, default 8): views per object, e.g. VIEWS=16 bash scripts/eval_val8.sh
#   runs/val16 gpnet (each count of views is its own fixed, cached set)
# Resumable: a finished run (OUT/<camera>/<name>/results.json) is not run again.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=$1 NAME=$2 CAMERA=${3:-} VIEWS=${VIEWS:-8}
name=${NAME%%=*}
dir="$OUT/${CAMERA:-ideal}/$name"
if [ -f "$dir/results.json" ]; then echo "[val8] $dir: done already"; exit 0; fi
args=(--planner "$name"); [[ $NAME == *=* ]] && args=(--checkpoint "$NAME")
[ -n "${CONTACTS:-}" ] && args+=(--contacts "$name=$CONTACTS")
cam=(); [ -n "$CAMERA" ] && cam=(--camera "$CAMERA")
mkdir -p "$dir"
echo "[val8] $name on ${CAMERA:-ideal} views ($(date -u +%H:%M))"
.venv/bin/gpnet eval "${args[@]}" "${cam[@]}" --data labels/gpnet_v2 --split val --views "$VIEWS" \
  --out "$dir" --title "validation set, 180 objects x $VIEWS views, ${CAMERA:-ideal}" > "$dir.log" 2>&1
tail -n 12 "$dir/table.md"
