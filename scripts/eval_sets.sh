#!/usr/bin/env bash
# The evaluation sets of docs/RESULTS.md ("Evaluation sets") for the planners given, 4 views an
# object, seed 0, so that a new model pairs with earlier runs of the same sets (`gpnet compare`):
#   val_real    60 of pybullet_data's random_urdfs 300-399 (validation)
#   named       pybullet_data's 8 named objects (scripts/eval_common.sh)
#   test_proc   the procedural test split of labels/gpnet_v2
#   test_v4cat  the test split of shape version 3 (labels/gpnet_v4_categories)
# Usage: bash scripts/eval_sets.sh OUT [PLANNER ARGS of gpnet eval; default --planner gpnet]
# e.g. bash scripts/eval_sets.sh docs/results/v9 --planner gpnet (the shipped model alone; antipodal's
# runs of the same views are in docs/results/v8). Resumable: a set whose results.json exists is skipped.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=$1; shift
PLANNERS=("$@"); [ ${#PLANNERS[@]} -eq 0 ] && PLANNERS=(--planner gpnet)
source scripts/eval_common.sh   # PD, NAMED, VAL_REAL
one() {   # NAME TITLE ARGS...
  local name=$1 title=$2; shift 2
  if [ -f "$OUT/$name/results.json" ]; then echo "[eval_sets] $name: done already"; return 0; fi
  mkdir -p "$OUT"
  echo "[eval_sets] $name ($(date -u +%H:%M))"
  .venv/bin/gpnet eval "${PLANNERS[@]}" "$@" --views 4 --out "$OUT/$name" --title "$title" > "$OUT/$name.log" 2>&1
  tail -n 2 "$OUT/$name.log"
}
one val_real "Validation real shapes (random_urdfs 300-399)" "${VAL_REAL[@]}"
one named "pybullet_data named objects" "${NAMED[@]}"
one test_proc "Procedural test split (labels/gpnet_v2)" --data labels/gpnet_v2 --split test
one test_v4cat "Procedural test split, shape version 3 (labels/gpnet_v4_categories)" \
  --data labels/gpnet_v4_categories --split test
