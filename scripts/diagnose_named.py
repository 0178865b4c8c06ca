"""Per view of one evaluation object, the top grasp of GPNet and of antipodal: its label trial's
outcome, width, centre (object frame, mm) and the z of its approach and closing axes.

Usage: .venv/bin/python scripts/diagnose_named.py PATH [--views 16]
  PATH: a file under pybullet_data (e.g. objects/mug.urdf, duck_vhacd.urdf: evaluation-only
  objects; never random_urdfs 400-999). What docs/RESULTS.md says about the mug and the duck.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path


def main() -> int:
    import numpy as np
    import pybullet_data

    from gpnet_ros.core.reserved_objects import RESERVED_FROM, random_urdf_index
    from gpnet_ros.core.trial_label import TrialLabel
    from gpnet_ros.eval.harness import file_objects, simulate
    from gpnet_ros.planning.registry import PlanRequest, available_planners, plan_grasps
    from gpnet_ros.sim.world import TrialWorld

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("path")
    p.add_argument("--views", type=int, default=16)
    args = p.parse_args()
    index = random_urdf_index(args.path)
    if index is not None and index >= RESERVED_FROM:
        p.error(f"random_urdfs {index} is reserved for independent evaluation")
    registry = available_planners()
    with tempfile.TemporaryDirectory() as tmp:
        obj = file_objects([str(Path(pybullet_data.getDataPath()) / args.path)], Path(tmp), views=args.views)[0]
        for name in ("gpnet", "antipodal"):
            planner = registry[name]()
            print(name)
            with TrialWorld() as world:
                world.load_object(obj.model)
                for vi, pts in enumerate(obj.views):
                    res = plan_grasps(planner, PlanRequest(points=pts, table_height=0.0, frame="object", seed=vi,
                                                           viewpoint=obj.viewpoints[vi]))
                    g = res.grasps
                    if len(g) == 0:
                        print(f"  view {vi}: no grasps")
                        continue
                    label = TrialLabel(int(simulate(world, obj.stable, g.subset(np.arange(1)))[0])).name
                    R, c = g.rotations[0], g.centres[0] * 1000
                    print(f"  view {vi}: {label:9s} {len(g)} grasps, width {g.widths[0] * 1000:.0f} mm, centre "
                          f"({c[0]:.0f}, {c[1]:.0f}, {c[2]:.0f}), approach z {R[2, 2]:+.2f}, axis z {R[2, 0]:+.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
