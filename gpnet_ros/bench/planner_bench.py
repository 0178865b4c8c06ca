"""``gpnet bench planners``: median latency of each planner per cloud (plan_grasps: checks,
object frame, planning, NMS), for clouds of 1024 and 4096 points rendered from procedural
objects, on this machine."""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from gpnet_ros.planning.registry import PlanRequest, available_planners, plan_grasps


def bench_clouds(sizes=(1024, 4096), categories=("soda_can", "mug", "toy_car"),
                 seed: int = 0) -> dict[int, list[np.ndarray]]:
    """Object-frame partial clouds of exactly each size (two rendered views per object)."""
    return {n: [c for c, _ in v] for n, v in bench_views(sizes, categories, seed).items()}


def bench_views(sizes=(1024, 4096), categories=("soda_can", "mug", "toy_car"),
                seed: int = 0) -> dict[int, list[tuple[np.ndarray, np.ndarray]]]:
    """(object-frame partial cloud of exactly each size, its camera's position (3,)) for two
    rendered views per object."""
    from gpnet_ros.objects.procedural import generate_object
    from gpnet_ros.sim.views import CameraIntrinsics, render_views
    from gpnet_ros.sim.world import TrialWorld

    rng = np.random.default_rng(seed)
    views = []
    with tempfile.TemporaryDirectory() as tmp, TrialWorld() as world:
        for i, c in enumerate(categories):
            model = generate_object(c, seed, Path(tmp))
            stable = world.settle(model, seed + i)
            views += [(v.points, np.asarray(v.T_object_camera)[:3, 3])
                      for v in render_views(model.mesh_path, stable.T_world_model, stable.T_world_object,
                                            2, seed + i, intrinsics=CameraIntrinsics.from_fov(640, 480, 45.0))]
    return {n: [(v[rng.choice(len(v), n, replace=len(v) < n)], eye) for v, eye in views] for n in sizes}


def run_planner_bench(names: list[str] | None = None, sizes=(1024, 4096), repeats: int = 3,
                      viewpoint: bool = True, models: dict[str, str] | None = None,
                      contacts: dict[str, int] | None = None) -> dict:
    """``viewpoint``: each request names its camera's position (the planners' occlusion check
    runs, as in gpnet eval, gpnet protocol and grasp_server). ``models``: more GPNet planners,
    name -> checkpoint (e.g. the v2 model from git history beside the shipped one);
    ``contacts``: name -> contact points such a planner samples (default: its model's). The planners
    take turns on each cloud, so that a machine whose speed drifts during the run (shared hosts
    do; docs/DESIGN_NOTES.md, gpnet_ros/bench/planner_bench.py) slows them alike and their
    ratio holds. Each planner's median stage times (its GraspSet stats: backbone, proposals,
    classification, checks) come with its latency."""
    registry = available_planners()
    names = names or sorted(registry)
    clouds = bench_views(sizes)
    planners = {name: registry[name]() for name in names}
    for name, path in (models or {}).items():
        from gpnet_ros.planning.gpnet_planner import GPNetPlanner

        planners[name] = GPNetPlanner.from_checkpoint(Path(path), name=name, num_contacts=(contacts or {}).get(name))
    times: dict[str, dict[int, list[float]]] = {name: {n: [] for n in clouds} for name in planners}
    stages: dict[str, dict[int, list[dict]]] = {name: {n: [] for n in clouds} for name in planners}
    for n, cs in clouds.items():
        for planner in planners.values():
            plan_grasps(planner, PlanRequest(points=cs[0][0], frame="object"))  # warm-up
        for r in range(repeats):
            for i, (c, eye) in enumerate(cs):
                request = PlanRequest(points=c, frame="object", seed=r * 31 + i, viewpoint=eye if viewpoint else None)
                for name, planner in planners.items():
                    t0 = time.perf_counter()
                    result = plan_grasps(planner, request)
                    times[name][n].append(time.perf_counter() - t0)
                    stages[name][n].append(result.planner_stats)
    return {name: {n: {"median_s": statistics.median(t), "runs": len(t), "times_s": t,
                       "stages_s": _stage_medians(stages[name][n]),
                       "fallbacks": sum(int(s.get("contacts_fallback", 0)) for s in stages[name][n])}
                   for n, t in by_size.items()}
            for name, by_size in times.items()}


def paired_ratios(times: list[float], base: list[float]) -> tuple[float, float, float]:
    """Median and quartiles of ``times[j] / base[j]``: two planners' latencies on the same
    request j, run one after the other (a speed drift of the machine between requests cancels
    in each ratio, which the ratio of the two medians does not have)."""
    if len(times) != len(base) or not times:
        raise ValueError(f"paired ratios need runs of the same requests ({len(times)} against {len(base)})")
    ratios = [t / b for t, b in zip(times, base, strict=True)]
    if len(ratios) == 1:
        return ratios[0], ratios[0], ratios[0]
    q = statistics.quantiles(ratios, n=4)
    return q[1], q[0], q[2]


#: The GPNet planner's stages (GraspSet stats, seconds) and what the network is of them.
STAGES = ("backbone", "proposals", "classification", "checks")
NETWORK = ("backbone", "proposals", "classification")


def _stage_medians(stats: list[dict]) -> dict[str, float]:
    """Median seconds of each stage the planner reported in every run (none for a planner that
    reports none), and ``network``: the median of backbone + proposals + classification."""
    out = {k: statistics.median(s[k] for s in stats) for k in STAGES if stats and all(k in s for s in stats)}
    if stats and all(all(k in s for k in NETWORK) for s in stats):
        out["network"] = statistics.median(sum(s[k] for k in NETWORK) for s in stats)
    return out


def print_planner_bench(result: dict, viewpoint: bool = True, baseline: str = "antipodal") -> None:
    """The medians, and each planner's relative to ``baseline``'s in the same run (when it ran);
    the stage medians of the planners that report them."""
    import os

    print(f"planner latency per cloud (plan_grasps incl. NMS), {os.cpu_count()} CPUs, "
          + ("with the camera's position (occlusion check)" if viewpoint else "no viewpoint (no occlusion check)"))
    for name, r in result.items():
        print(f"  {name:12s} " + "  ".join(f"{n} pts: median {v['median_s'] * 1e3:7.1f} ms ({v['runs']} runs)"
                                          for n, v in r.items()))
    base = result.get(baseline)
    if base is not None:
        for name, r in result.items():
            if name != baseline:
                print(f"  {name} / {baseline}: " + "  ".join(f"{n} pts {v['median_s'] / base[n]['median_s']:.2f}x"
                                                            for n, v in r.items()))
                cells = []
                for n, v in r.items():
                    if "times_s" in v and "times_s" in base[n]:
                        mid, lo, hi = paired_ratios(v["times_s"], base[n]["times_s"])
                        cells.append(f"{n} pts {mid:.2f}x [{lo:.2f}, {hi:.2f}]")
                if cells:
                    print(f"  {name} / {baseline}, request by request (median [quartiles]): " + "  ".join(cells))
    for name, r in result.items():
        for n, v in r.items():
            st = v.get("stages_s", {})
            if st:
                print(f"  {name:12s} {n} pts stages (median ms): " + "  ".join(f"{k} {t * 1e3:.1f}"
                                                                            for k, t in st.items()))
            if v.get("fallbacks"):   # a contact head's kept contacts gave nothing: every contact planned
                print(f"  {name:12s} {n} pts: planned from every contact on {v['fallbacks']} of {v['runs']} clouds")
