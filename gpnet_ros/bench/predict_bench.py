"""``gpnet bench predict``: latency of one GPNet prediction (model load excluded) on this
machine: median and p95 over rendered clouds of 1024 and 2048 input points, peak memory, and
the time per stage (backbone, proposals, classification, gripper checks, the rest: crop, NMS,
poses). Each ``checks`` setting of the planner is measured in the same run, interleaved cloud
by cloud, so their ratio does not depend on how busy the machine was."""
from __future__ import annotations

import copy
import resource
import statistics
import time
from dataclasses import replace
from pathlib import Path

import torch

from gpnet_ros.bench.planner_bench import bench_clouds
from gpnet_ros.planning.registry import PlanRequest, plan_grasps

STAGES = ("backbone", "proposals", "classification", "checks")


def run_predict_bench(model_path: Path | None = None, sizes=(1024, 2048), repeats: int = 5, threads: int = 2,
                      naive: bool = False, checks: tuple[str, ...] = ("none", "cloud")) -> dict:
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner

    torch.set_num_threads(threads)
    base = GPNetPlanner.from_checkpoint(model_path, naive=naive)
    clouds = bench_clouds(sizes)
    out = {"checkpoint": base.info["checkpoint"], "threads": threads, "checks": list(checks), "sizes": {}}
    for n, cs in clouds.items():
        # the network sees n points: feed n-point clouds with a model configured for n inputs
        model = copy.deepcopy(base.model)  # the loaded model's own config is left as it was
        model.config = replace(model.config, num_points=n)
        planners = {c: replace(base, model=model, checks=c) for c in checks}
        for planner in planners.values():
            plan_grasps(planner, PlanRequest(points=cs[0], frame="object"))  # warm-up
        times = {c: [] for c in checks}
        stages = {c: [] for c in checks}
        for r in range(repeats):
            for i, cloud in enumerate(cs):
                for c, planner in planners.items():
                    t0 = time.perf_counter()
                    result = plan_grasps(planner, PlanRequest(points=cloud, frame="object", seed=r * 17 + i))
                    times[c].append(time.perf_counter() - t0)
                    stages[c].append(result.planner_stats)
        out["sizes"][n] = {}
        for c in checks:
            ts = sorted(times[c])
            stage_median = {k: statistics.median(s.get(k, 0.0) for s in stages[c]) for k in STAGES}
            stage_median["rest (crop, NMS, poses)"] = max(statistics.median(ts) - sum(stage_median.values()), 0.0)
            out["sizes"][n][c] = {"median_s": statistics.median(ts), "p95_s": ts[int(0.95 * (len(ts) - 1))],
                                  "runs": len(ts), "stages_s": stage_median,
                                  "proposals_evaluated": statistics.median(s["proposals_evaluated"] for s in stages[c])}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def print_predict_bench(r: dict) -> None:
    print(f"GPNet prediction latency ({r['checkpoint']}, {r['threads']} torch threads, model load excluded):")
    for n, by_checks in r["sizes"].items():
        base_name, first = next(iter(by_checks.items()))
        for c, v in by_checks.items():
            ratio = "" if v is first else f"   ({v['median_s'] / first['median_s']:.2f}x checks={base_name})"
            print(f"  {n:5d} points, checks={c:5s}: median {v['median_s'] * 1e3:6.1f} ms   "
                  f"p95 {v['p95_s'] * 1e3:6.1f} ms   "
                  f"({v['runs']} runs, {v['proposals_evaluated']:.0f} proposals){ratio}")
            print("        stages (median): " + ", ".join(f"{k} {t * 1e3:.1f} ms" for k, t in v["stages_s"].items()))
    print(f"  peak memory (process RSS): {r['peak_rss_mb']:.0f} MB")
