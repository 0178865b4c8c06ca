"""Re-trial the grasps of a committed label set with today's trial code and report how many keep
their stored label: what a change to gpnet_ros/sim/trial.py would do to the labels, before
deciding whether they are regenerated (docs/DESIGN_NOTES.md, "Trials independent of their order").

Every ``--every``-th training object of a shard; each object in a fresh world, its stored resting
pose, grasps at their stored depths with their contacts, the generator's trial settings from the
manifest. Prints one line per object and the totals (agreement, flips from and to success).

Usage: .venv/bin/python scripts/label_agreement.py labels/gpnet_v2 random_urdfs [--every 10]
[--settle] (``--settle``: settle the object in the world first, as generation does: the old
trials (TRIAL_RESET 1) kept settling's table contacts, so only then do they replay their labels).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def agreement(labels: Path, shard: str, every: int = 10, settle: bool = False) -> dict:
    """Counts over the re-trialled grasps: trials, agree, to_success, from_success."""
    from gpnet_ros.core.trial_label import TrialLabel
    from gpnet_ros.data import labels as label_set
    from gpnet_ros.data.generate import GenerateConfig
    from gpnet_ros.objects.model import read_object
    from gpnet_ros.sim.trial import TrialConfig, run_trials
    from gpnet_ros.sim.world import TrialWorld

    manifest = label_set.read_label_manifest(labels)
    folder = label_set.rebuild_objects(labels, shard, Path("data/objects") / labels.name / shard, manifest)
    a = label_set.load_shard(labels, shard, manifest)
    gen = manifest["generator"]
    config = GenerateConfig(trial=TrialConfig(**gen["trial"]),
                             open_width_by_category=gen.get("open_width_by_category") or {})
    counts = {"trials": 0, "agree": 0, "to_success": 0, "from_success": 0}
    t0 = time.perf_counter()
    for k in range(0, len(a["names"]), every):
        if a["splits"][k] != "train":
            continue
        name = str(a["names"][k])
        rows = label_set.object_rows(a, k)
        model = read_object(folder / f"{name}.json")
        stable = label_set.stable_pose(a, k)
        grasps = label_set.trialled_grasps(a, rows)
        contacts = (a["grasp_contacts1"][rows].astype(float), a["grasp_contacts2"][rows].astype(float))
        with TrialWorld() as world:
            world.load_object(model)
            if settle:
                world.settle(model, stable.seed)
            new = run_trials(world, stable, grasps, config.trial_for(model.category), contacts=contacts).labels
        old = a["grasp_labels"][rows]
        ok_old, ok_new = old == TrialLabel.SUCCESS, new == TrialLabel.SUCCESS
        counts["trials"] += len(old)
        counts["agree"] += int(np.sum(old == new))
        counts["to_success"] += int(np.sum(~ok_old & ok_new))
        counts["from_success"] += int(np.sum(ok_old & ~ok_new))
        print(f"{name}: {len(old)} grasps; so far {counts['agree'] / counts['trials']:.3f} of {counts['trials']} "
              f"agree ({counts['from_success']} from success, {counts['to_success']} to success; "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("labels", type=Path)
    ap.add_argument("shard")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--settle", action="store_true")
    args = ap.parse_args()
    from gpnet_ros.sim.trial import TRIAL_RESET

    c = agreement(args.labels, args.shard, args.every, args.settle)
    if not c["trials"]:
        raise SystemExit(f"no training object among every {args.every}th of {args.shard}")
    print(f"TRIAL_RESET {TRIAL_RESET}, {args.labels}:{args.shard}: {c['agree'] / c['trials']:.4f} of {c['trials']} "
          f"trials keep their label; {c['from_success']} lose success, {c['to_success']} gain it")


if __name__ == "__main__":
    main()
