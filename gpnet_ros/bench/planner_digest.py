"""A digest of every planner's grasps on fixed rendered clouds, for refactors that must not change
behaviour: the same digests before and after mean the same grasps, scores and widths, bit for bit.

    python -m gpnet_ros.bench.planner_digest      # JSON: planner -> [grasps, sha256 prefix]
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from gpnet_ros.bench.planner_bench import bench_clouds
from gpnet_ros.planning.registry import PlanRequest, available_planners, plan_grasps

CATEGORIES = ("soda_can", "mug", "toy_car", "bottle")


def planner_digests(points: int = 1024) -> dict[str, list]:
    """{planner: [grasps over all clouds, first 16 hex digits of the sha256 of their arrays]}."""
    clouds = bench_clouds((points,), categories=CATEGORIES)[points]
    out = {}
    for name, factory in sorted(available_planners().items()):
        planner = factory()
        h, n = hashlib.sha256(), 0
        for i, pts in enumerate(clouds):
            g = plan_grasps(planner, PlanRequest(points=pts, frame="object", seed=7 + i)).grasps
            for a in (g.centres, g.rotations, g.widths, g.scores):
                h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
            n += len(g)
        out[name] = [n, h.hexdigest()[:16]]
    return out


if __name__ == "__main__":
    print(json.dumps(planner_digests(), sort_keys=True))
