"""A digest of every planner's grasps on fixed rendered clouds, for refactors that must not change
behaviour: the same digests before and after mean the same grasps, scores and widths, bit for bit.

    python -m gpnet_ros.bench.planner_digest      # JSON: planner -> [grasps, sha256 prefix]

Each planner runs twice on every cloud: without a viewpoint ("<planner>") and with the rendering
camera's position ("<planner>+viewpoint", the occlusion check on).
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from gpnet_ros.bench.planner_bench import bench_views
from gpnet_ros.planning.registry import PlanRequest, available_planners, plan_grasps

CATEGORIES = ("soda_can", "mug", "toy_car", "bottle")


def planner_digests(points: int = 1024) -> dict[str, list]:
    """{planner[+viewpoint]: [grasps over all clouds, first 16 hex digits of the sha256 of their
    arrays]}."""
    views = bench_views((points,), categories=CATEGORIES)[points]
    out = {}
    for name, factory in sorted(available_planners().items()):
        planner = factory()
        for suffix, with_viewpoint in (("", False), ("+viewpoint", True)):
            h, n = hashlib.sha256(), 0
            for i, (pts, eye) in enumerate(views):
                g = plan_grasps(planner, PlanRequest(points=pts, frame="object", seed=7 + i,
                                                     viewpoint=eye if with_viewpoint else None)).grasps
                for a in (g.centres, g.rotations, g.widths, g.scores):
                    h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
                n += len(g)
            out[name + suffix] = [n, h.hexdigest()[:16]]
    return out


if __name__ == "__main__":
    print(json.dumps(planner_digests(), sort_keys=True))
