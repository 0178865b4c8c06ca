#!/usr/bin/env bash
# Issue-31 acceptance evaluation: a GPNet checkpoint (default runs/gpnet_v3/best.pt), the v2 model
# (models/gpnet.pt, as planner gpnet_v2) and the antipodal baseline on the same
# views and trials, paired:
#   val_real    60 of pybullet_data's random_urdfs 300-399 (validation), 4 views each
#   test_proc   the procedural test split of labels/gpnet_v2 (8 categories + 8 families), 4 views each
#   named       pybullet_data's mug, duck, teddy, jenga, lego, cube_small, sphere_small, block
#   protocol    the lift protocol, 3 trials, on 30 validation objects (random_urdfs 300-358, even)
# One evaluation after the other (two at once would double every planning time). Logs: OUT/*.log.
# Usage: bash scripts/eval_v3.sh [MODEL=runs/gpnet_v3/best.pt] [OUT=docs/results/v3]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
MODEL="${1:-runs/gpnet_v3/best.pt}"; OUT="${2:-docs/results/v3}"
GPNET=.venv/bin/gpnet
source scripts/eval_common.sh   # PD, NAMED, PROTOCOL, VAL_REAL, named_and_protocol
PLANNERS=(--planner gpnet --planner antipodal --model "$MODEL" --checkpoint gpnet_v2=models/gpnet.pt)
mkdir -p "$OUT"
"$GPNET" eval "${PLANNERS[@]}" "${VAL_REAL[@]}" --views 4 --out "$OUT/val_real" \
  --title "Validation real shapes (random_urdfs 300-399)" > "$OUT/val_real.log" 2>&1
"$GPNET" eval "${PLANNERS[@]}" --data labels/gpnet_v2 --split test --views 4 \
  --out "$OUT/test_proc" --title "Procedural test split (labels/gpnet_v2)" > "$OUT/test_proc.log" 2>&1
named_and_protocol "$OUT" "$MODEL" "${PLANNERS[@]}"
