#!/usr/bin/env bash
# The evaluation behind docs/results/: GPNet, GPNet-Naive, GPNet with the table check alone (no
# cloud checks), antipodal and random on the dataset's test split and on pybullet_data objects,
# one table each (two processes side by side).
# Usage: bash scripts/eval_all.sh [OUT=docs/results] [VIEWS=4]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-docs/results}"; VIEWS="${2:-4}"
GPNET=.venv/bin/gpnet
PD=$(.venv/bin/python -c "import pybullet_data; print(pybullet_data.getDataPath())")
PLANNERS=(--planner gpnet --planner gpnet_naive --planner gpnet_table_only --planner antipodal --planner random)
mkdir -p "$OUT"
"$GPNET" eval "${PLANNERS[@]}" --data data/gpnet_v1 --split test --views "$VIEWS" \
  --out "$OUT/test_split" --title "Test split (40 unseen procedural objects)" > "$OUT/test_split.log" 2>&1 &
p1=$!
"$GPNET" eval "${PLANNERS[@]}" --views "$VIEWS" --out "$OUT/pybullet_objects" --title "pybullet_data objects" \
  --object "$PD/objects/mug.urdf" --object "$PD/duck_vhacd.urdf" --object "$PD/teddy_vhacd.urdf" \
  --object "$PD/random_urdfs/000/000.urdf" --object "$PD/random_urdfs/001/001.urdf" \
  --object "$PD/random_urdfs/002/002.urdf" > "$OUT/pybullet_objects.log" 2>&1 &
p2=$!
r1=0; r2=0; wait $p1 || r1=$?; wait $p2 || r2=$?  # both statuses (`wait A B` returns only B's)
[ $r1 -eq 0 ] && [ $r2 -eq 0 ] || { echo "a run failed: exit $r1 and $r2" >&2; exit 1; }
cat "$OUT/test_split/table.md" "$OUT/pybullet_objects/table.md"
