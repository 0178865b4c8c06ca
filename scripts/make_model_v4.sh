#!/usr/bin/env bash
# Train GPNet v4 (config/gpnet_v4.yaml: the v3 network, online views through the camera models
# and a hand-eye error) on the committed labels, fine-tuned from v2 (INIT, default models/gpnet.pt); resumable like
# scripts/make_model_v3.sh, which it runs (RUN, KEPT, CONFIG, DATA, INIT, STEPS the same).
# Usage: bash scripts/make_model_v4.sh          (train; log runs/gpnet_v4.log)
#        bash scripts/make_model_v4.sh save     (the run, pruned, into checkpoints/v4/ for a commit)
# The pair without the cameras:
#   CONFIG=config/gpnet_v4_ideal.yaml RUN=runs/gpnet_v4_ideal KEPT=checkpoints/v4/gpnet_v4_ideal \
#   bash scripts/make_model_v4.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export CONFIG="${CONFIG:-config/gpnet_v4.yaml}" RUN="${RUN:-runs/gpnet_v4}" KEPT="${KEPT:-checkpoints/v4/gpnet_v4}"
exec bash scripts/make_model_v3.sh "$@"
