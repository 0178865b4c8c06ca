"""Why GPNet and antipodal fail on three test cylinders of labels/gpnet_v2 (models/README.md):
grasps per view and their median width, for GPNet with each of its checks and for antipodal.
Run from the repository root: .venv/bin/python docs/results/v3/diagnostics/cylinders.py"""
from dataclasses import replace
from pathlib import Path

import numpy as np

from gpnet_ros.eval.harness import label_objects
from gpnet_ros.planning.antipodal_planner import AntipodalPlanner
from gpnet_ros.planning.gpnet_planner import GPNetPlanner
from gpnet_ros.planning.registry import PlanRequest, plan_grasps

NAMES = ("cylinder_1025", "cylinder_1026", "cylinder_1031")


def main() -> None:
    objects = [o for o in label_objects(Path("labels/gpnet_v2"), Path("data/objects/gpnet_v2"), "test")
               if o.name in NAMES]
    gpnet = GPNetPlanner.from_checkpoint()
    planners = {"gpnet": gpnet, "gpnet_nochecks": replace(gpnet, checks="none"),
                "gpnet_table": replace(gpnet, checks="table"), "antipodal": AntipodalPlanner()}
    for o in objects:
        axis = o.stable.T_world_model[:3, 2]   # the cylinder's axis (model z), world frame
        print(o.name, "extents mm", np.round(np.sort(o.model.extents) * 1e3), "axis", np.round(axis, 2),
              "positive labels", len(o.gt_centres))
        for name, planner in planners.items():
            per_view = []
            for vi, pts in enumerate(o.views):
                request = PlanRequest(points=pts, table_height=0.0, max_grasps=50, frame="object", seed=vi,
                                      viewpoint=o.viewpoints[vi])
                g = plan_grasps(planner, request).grasps
                per_view.append((len(g), round(float(np.median(g.widths)) * 1e3) if len(g) else None))
            print("   ", name, "(grasps, median width mm) per view:", per_view)


if __name__ == "__main__":
    main()
