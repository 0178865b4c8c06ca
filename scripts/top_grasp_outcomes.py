"""How each planner's top grasp ends in the label trial, counted over a label set's validation
views: success, slipped (FAILURE), collided, closed on nothing (UNTOUCHED), or no grasp at all.
Where the failures are, before anything is tuned.

Usage: .venv/bin/python scripts/top_grasp_outcomes.py [--labels labels/gpnet_v2] [--views 2]
       [--planner gpnet --planner antipodal]
The validation split only (random_urdfs 300-399 and the procedural validation objects), on its
fixed, cached views (the set of that many views per object that scripts/eval_val8.sh uses).
"""
from __future__ import annotations

import argparse
import collections
from pathlib import Path


def main() -> int:
    import numpy as np

    from gpnet_ros.core.trial_label import TrialLabel
    from gpnet_ros.eval.harness import label_objects, simulate
    from gpnet_ros.planning.registry import PlanRequest, available_planners, plan_grasps
    from gpnet_ros.sim.world import TrialWorld

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--labels", type=Path, default=Path("labels/gpnet_v2"))
    p.add_argument("--objects", type=Path, default=Path("data/objects"))
    p.add_argument("--views", type=int, default=2)
    p.add_argument("--planner", action="append", default=None)
    args = p.parse_args()
    objects = label_objects(args.labels, args.objects / args.labels.name, "val", views=args.views)
    registry = available_planners()
    for name in args.planner or ["gpnet", "antipodal"]:
        planner, counts = registry[name](), collections.Counter()
        for oi, obj in enumerate(objects):
            with TrialWorld() as world:
                world.load_object(obj.model)
                for vi, pts in enumerate(obj.views):
                    request = PlanRequest(points=pts, table_height=0.0, frame="object", seed=oi * 101 + vi,
                                          viewpoint=obj.viewpoints[vi] if obj.viewpoints else None)
                    grasps = plan_grasps(planner, request).grasps
                    if len(grasps) == 0:
                        counts["no grasps"] += 1
                        continue
                    counts[TrialLabel(int(simulate(world, obj.stable, grasps.subset(np.arange(1)))[0])).name] += 1
        n = sum(counts.values())
        print(f"{name}: {n} views, top grasp: " + ", ".join(f"{k} {v} ({100 * v / n:.1f} %)"
                                                            for k, v in counts.most_common()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
