"""A run folder in the few megabytes a commit can carry, so that a run outlives its machine:
``last.pt`` without the optimiser state (``gpnet train --resume`` then goes on from its step with
fresh Adam moments), ``best.pt`` and ``history.jsonl`` as they are.

    python -m gpnet_ros.training.prune runs/gpnet_v2 checkpoints/v2/gpnet_v2
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

from gpnet_ros.model.checkpoint import read_checkpoint, write_payload

KEPT = ("best.pt", "history.jsonl")


def prune_run(run: Path, out: Path) -> list[Path]:
    """Write the pruned copy of run folder ``run`` into ``out``; returns the files written."""
    run, out = Path(run), Path(out)
    payload = read_checkpoint(run / "last.pt")
    payload.pop("optimizer", None)
    payload["pruned"] = True
    out.mkdir(parents=True, exist_ok=True)
    written = [write_payload(out / "last.pt", payload)]
    for name in KEPT:
        if (run / name).is_file():
            shutil.copyfile(run / name, out / name)
            written.append(out / name)
    return written


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m gpnet_ros.training.prune RUN_DIR OUT_DIR", file=sys.stderr)
        return 2
    for path in prune_run(Path(args[0]), Path(args[1])):
        print(f"{path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
