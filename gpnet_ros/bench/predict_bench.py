"""``gpnet bench predict``: latency of one GPNet prediction (model load excluded) on this
machine: median and p95 over rendered clouds of 1024 and 2048 input points, peak memory, and
the share of time per stage (backbone, proposals, classification, gripper checks, NMS)."""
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


def run_predict_bench(model_path: Path | None = None, sizes=(1024, 2048), repeats: int = 5, threads: int = 2,
                      naive: bool = False) -> dict:
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner

    torch.set_num_threads(threads)
    base = GPNetPlanner.from_checkpoint(model_path, naive=naive)
    clouds = bench_clouds(sizes)
    out = {"checkpoint": base.info["checkpoint"], "threads": threads, "sizes": {}}
    for n, cs in clouds.items():
        # the network sees n points: feed n-point clouds with a model configured for n inputs
        model = copy.deepcopy(base.model)  # the loaded model's own config is left as it was
        model.config = replace(model.config, num_points=n)
        planner = replace(base, model=model)
        plan_grasps(planner, PlanRequest(points=cs[0], frame="object"))  # warm-up
        times, stages = [], []
        for r in range(repeats):
            for i, c in enumerate(cs):
                t0 = time.perf_counter()
                plan_grasps(planner, PlanRequest(points=c, frame="object", seed=r * 17 + i))
                times.append(time.perf_counter() - t0)
                stages.append(dict(planner.last_timing))
        times.sort()
        stage_median = {k: statistics.median(s[k] for s in stages) for k in ("backbone", "proposals", "classification", "checks")}
        stage_median["rest (crop, NMS, poses)"] = max(statistics.median(times) - sum(stage_median.values()), 0.0)
        out["sizes"][n] = {"median_s": statistics.median(times), "p95_s": times[int(0.95 * (len(times) - 1))],
                           "runs": len(times), "stages_s": stage_median,
                           "proposals_evaluated": statistics.median(s["proposals_evaluated"] for s in stages)}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def print_predict_bench(r: dict) -> None:
    print(f"GPNet prediction latency ({r['checkpoint']}, {r['threads']} torch threads, model load excluded):")
    for n, v in r["sizes"].items():
        print(f"  {n:5d} points: median {v['median_s'] * 1e3:6.1f} ms   p95 {v['p95_s'] * 1e3:6.1f} ms   ({v['runs']} runs, "
              f"{v['proposals_evaluated']:.0f} proposals)")
        print("        stages (median): " + ", ".join(f"{k} {t * 1e3:.1f} ms" for k, t in v["stages_s"].items()))
    print(f"  peak memory (process RSS): {r['peak_rss_mb']:.0f} MB")
