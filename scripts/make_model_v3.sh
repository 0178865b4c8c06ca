#!/usr/bin/env bash
# Train GPNet v3 (config/gpnet_v3.yaml) on the committed labels (labels/gpnet_v2) with views
# rendered online, fine-tuned from the v2 model (models/gpnet.pt); resumable:
# re-run it and it goes on from runs/gpnet_v3/last.pt, or from checkpoints/v3/gpnet_v3/last.pt
# (the committed copy) on a fresh machine. Objects are rebuilt into data/objects on first use
# (about 3 minutes). Log: runs/gpnet_v3.log.
# Usage: bash scripts/make_model_v3.sh          (train; STEPS=N to stop earlier)
#        bash scripts/make_model_v3.sh save     (the run, pruned, into checkpoints/v3/ for a commit)
# FRACTION=F trains on that share of the training objects (a learning curve).
# DATA, RUN, KEPT, CONFIG and INIT override the label sets, the run folder, its committed copy, the
# training config (default config/gpnet_v3.yaml) and the weights it starts from, e.g. the
# shape-version-3 cylinders (docs/DATASETS.md):
#   DATA="labels/gpnet_v2:random_urdfs,families labels/gpnet_v3_categories" RUN=runs/gpnet_v3s \
#   KEPT=checkpoints/v3/gpnet_v3s bash scripts/make_model_v3.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
GPNET=.venv/bin/gpnet
RUN="${RUN:-runs/gpnet_v3}"
KEPT="${KEPT:-checkpoints/v3/gpnet_v3}"
CONFIG="${CONFIG:-config/gpnet_v3.yaml}"
INIT="${INIT:-models/gpnet.pt}"
read -r -a DATA_SETS <<< "${DATA:-labels/gpnet_v2}"
if [ "${1:-}" = save ]; then  # last.pt without the optimiser state, best.pt, history.jsonl
  .venv/bin/python -m gpnet_ros.training.prune "$RUN" "$KEPT"
  exit 0
fi
if [ ! -f "$RUN/last.pt" ] && [ -f "$KEPT/last.pt" ]; then  # a committed run resumes here
  mkdir -p "$RUN" && cp "$KEPT/"* "$RUN/"
fi
extra=(); [ -n "${STEPS:-}" ] && extra+=(--steps "$STEPS")
[ -n "${FRACTION:-}" ] && extra+=(--train-fraction "$FRACTION")
mkdir -p runs
"$GPNET" train --data "${DATA_SETS[@]}" --objects data/objects --config "$CONFIG" \
  --init "$INIT" --out "$RUN" --resume "${extra[@]}" >> "$RUN.log" 2>&1
echo "done: $RUN/best.pt"
