#!/usr/bin/env bash
# A closed-loop demo with a fault: NODE (default grasp_server) is killed with SIGKILL right after
# the first trial; the launcher respawns it, the interrupted trial is recorded as failed with the
# reason, and the run goes on.
# Usage: bash scripts/fault_demo.sh [OUT_DIR] [NODE]   (default out/fault_demo grasp_server)
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-$ROOT/out/fault_demo}"
NODE="${2:-grasp_server}"
rm -rf "$OUT"; mkdir -p "$OUT"
"$ROOT/.venv/bin/gpnet" demo --object soda_can:1001 --object mug:1002 --trials 2 --planner antipodal \
  --out "$OUT" > "$OUT/console.txt" 2>&1 &
DEMO=$!
until grep -q "trial 1/2" "$OUT/console.txt" 2>/dev/null; do
  sleep 0.5
  kill -0 "$DEMO" 2>/dev/null || { cat "$OUT/console.txt"; exit 1; }
done
PID=$(pgrep -P "$DEMO" -f "lib/gpnet_ros/$NODE")
echo "[fault_demo] SIGKILL to $NODE (pid $PID)"
kill -9 "$PID"
wait "$DEMO"; rc=$?
cat "$OUT/console.txt"
echo "[fault_demo] demo exit code $rc"
exit $rc
