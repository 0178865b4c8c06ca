"""``gpnet bench data``: physics trials per second per core and the share of time per stage of
dataset generation, on a fixed seeded object set (one object of each category)."""
from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from gpnet_ros.data.generate import GenerateConfig, generate_object_arrays, label_shares
from gpnet_ros.objects.model import CATEGORIES
from gpnet_ros.objects.procedural import generate_object
from gpnet_ros.sim.trial import TrialConfig


def run_data_bench(grasps_per_object: int = 500, views: int = 8, seed: int = 0,
                   high_fidelity: bool = False) -> dict:
    config = GenerateConfig(grasps_per_object=grasps_per_object, views=views, seed=seed)
    if high_fidelity:
        config = replace(config, trial=TrialConfig.high_fidelity())
    stages: dict[str, float] = {}
    trials, trial_s, labels = 0, 0.0, []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        for category in CATEGORIES:
            generate_object(category, seed, Path(tmp))
        stages["objects"] = time.perf_counter() - t0
        for f in sorted(Path(tmp).glob("*.json")):
            arrays, stats = generate_object_arrays(f, config)
            for k, v in stats["timing_s"].items():
                stages[k] = stages.get(k, 0.0) + v
            trials += stats["trials"]
            trial_s += stats["timing_s"]["trials"]
            labels.append(arrays["grasp_labels"])
    total = sum(stages.values())
    all_labels = np.concatenate(labels)
    return {"objects": len(CATEGORIES), "trials": trials, "trials_per_s_per_core": trials / max(trial_s, 1e-9),
            "wall_s": total, "stage_share": {k: v / total for k, v in stages.items()},
            "stage_s": stages,
            "label_shares": label_shares(all_labels)}


def print_data_bench(result: dict) -> None:
    print(f"dataset generation benchmark: {result['objects']} objects (one per category), "
          f"{result['trials']} physics trials, one process")
    print(f"  physics trials: {result['trials_per_s_per_core']:.0f} trials/s per core")
    print(f"  total {result['wall_s']:.1f} s; time per stage:")
    for k, v in result["stage_share"].items():
        print(f"    {k:14s} {result['stage_s'][k]:7.2f} s  {v:6.1%}")
    print("  labels: " + ", ".join(f"{k} {v:.1%}" for k, v in result["label_shares"].items()))
