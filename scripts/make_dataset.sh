#!/usr/bin/env bash
# Generate the project's dataset in the background-friendly way: resumable (re-run continues),
# logs to data/<name>.log. Usage: bash scripts/make_dataset.sh [NAME] [PER_CATEGORY] [GRASPS] [VIEWS]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
NAME="${1:-gpnet_v1}"; PER_CATEGORY="${2:-25}"; GRASPS="${3:-4000}"; VIEWS="${4:-32}"
GPNET=.venv/bin/gpnet
mkdir -p data
[ -f "data/$NAME/objects/.done" ] || {
  "$GPNET" data objects --out "data/$NAME/objects" --per-category "$PER_CATEGORY" --seed 0
  touch "data/$NAME/objects/.done"
}
"$GPNET" data generate --objects "data/$NAME/objects" --out "data/$NAME" \
  --grasps-per-object "$GRASPS" --views "$VIEWS" --workers "$(nproc)" --seed 0
