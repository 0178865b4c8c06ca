#!/usr/bin/env bash
# The learning curve (docs/RESULTS.md): the v4 network and schedule (config/gpnet_v4_ideal.yaml:
# the cell camera's views; the camera presets made every v4 run worse, so the curve asks about the
# data alone; CONFIG overrides) trained on 25 %, 50 % and 100 % of the committed labels' training objects (a
# nested share by name hash, TrainConfig.train_fraction), each from GPNet v1's weights, which
# never saw these objects (v1 trained on 200 procedural objects of its own dataset; its file is
# models/gpnet.pt at commit 81a8e87). Each run is scripts/make_model_v4.sh: resumable, its
# committed copy under checkpoints/curve/ while it runs.
# Usage: bash scripts/make_learning_curve.sh             (the three shares, one after another)
#        FRACTIONS="0.25 0.5" bash scripts/make_learning_curve.sh   (some of them: two shells, two cores)
#        bash scripts/make_learning_curve.sh save          (every run, pruned, for a commit)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
mkdir -p runs
V1=runs/gpnet_v1_init.pt
[ -f "$V1" ] || git show 81a8e87:models/gpnet.pt > "$V1"
for f in ${FRACTIONS:-0.25 0.5 1.0}; do
  RUN="runs/curve_$f" KEPT="checkpoints/curve/curve_$f" FRACTION="$f" INIT="$V1" \
    CONFIG="${CONFIG:-config/gpnet_v4_ideal.yaml}" \
    bash scripts/make_model_v4.sh "$@"
done
