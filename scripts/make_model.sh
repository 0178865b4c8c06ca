#!/usr/bin/env bash
# Train the shipped models from scratch, resumably: dataset (regenerated from its seed if it is
# missing), then GPNet and GPNet-Naive side by side (one thread each), then GPNet fine-tuned from
# its best checkpoint (config/gpnet_finetune.yaml: lr 5e-4, a fresh schedule; the shipped
# models/gpnet.pt is that stage's best), then copy the best checkpoints to models/. Re-running
# continues where it stopped. Logs: runs/*.log.
# Usage: bash scripts/make_model.sh [STEPS]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
STEPS="${1:-}"
GPNET=.venv/bin/gpnet
mkdir -p runs models
bash scripts/make_dataset.sh gpnet_v1 25 4000 32
extra=(); [ -n "$STEPS" ] && extra=(--steps "$STEPS")
"$GPNET" train --data data/gpnet_v1 --config config/gpnet.yaml --out runs/gpnet --resume --threads 1 \
  "${extra[@]}" > runs/gpnet.log 2>&1 &
p1=$!
"$GPNET" train --data data/gpnet_v1 --config config/gpnet.yaml --out runs/gpnet_naive --naive \
  --resume --threads 1 "${extra[@]}" > runs/gpnet_naive.log 2>&1 &
p2=$!
r1=0; r2=0; wait $p1 || r1=$?; wait $p2 || r2=$?  # both statuses (`wait A B` returns only B's)
[ $r1 -eq 0 ] && [ $r2 -eq 0 ] || { echo "a run failed: exit $r1 and $r2" >&2; exit 1; }
"$GPNET" train --data data/gpnet_v1 --config config/gpnet_finetune.yaml --out runs/gpnet_finetune \
  --init runs/gpnet/best.pt --resume --threads 2 "${extra[@]}" > runs/gpnet_finetune.log 2>&1
cp runs/gpnet_finetune/best.pt models/gpnet.pt
cp runs/gpnet_naive/best.pt models/gpnet_naive.pt
echo "models/gpnet.pt and models/gpnet_naive.pt updated"
