#!/usr/bin/env bash
# Run the test suite in .venv (after scripts/setup_env.sh). Extra arguments go to pytest.
# pytest exit code 5 ("no tests collected") is an error here: an empty run proves nothing.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export AMENT_PREFIX_PATH="$ROOT/.venv"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONHASHSEED=0
"$ROOT/.venv/bin/python" -m pytest "$@"
rc=$?
if [ $rc -eq 5 ]; then echo "pytest collected no tests: failing" >&2; exit 1; fi
exit $rc
