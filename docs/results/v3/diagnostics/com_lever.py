"""Lever arm of gravity about each executed grasp's closing axis, |(COM - grasp centre) x g . x| / (m g),
for the trials of a `gpnet protocol` results.json on random_urdfs objects, by outcome
(docs/CELL_PARAMETERS.md). Usage: .venv/bin/python docs/results/v3/diagnostics/com_lever.py RESULTS.json"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p

from gpnet_ros.objects.loaders import load_object_spec, parse_object_spec
from gpnet_ros.sim.robot_world import RobotCell


def main(path: str) -> None:
    results = json.loads(Path(path).read_text())
    cache = Path(tempfile.mkdtemp())
    models, rows = {}, []
    with RobotCell(cache_dir=cache) as cell:
        for planner, trials in results["trials"].items():
            for t in trials:
                if "grasp_camera" not in t:
                    continue
                name = t["object"]
                if name not in models:
                    spec = f"pybullet_data/random_urdfs/{name}/{name}.urdf"
                    models[name] = load_object_spec(*parse_object_spec(spec), cache / "objects")
                cell.reset_scene(models[name], t["seed"])   # the trial's rest pose
                com = np.array(p.getBasePositionAndOrientation(cell.world.object_id, physicsClientId=cell.client)[0])
                T = cell.config.camera.matrix() @ np.asarray(t["grasp_camera"])
                r, x = com - T[:3, 3], T[:3, 0]
                rows.append((planner, t["success"], abs(np.dot(np.cross(r, [0.0, 0.0, -1.0]), x))))
    for planner in sorted({r[0] for r in rows}):
        for ok in (True, False):
            lever = np.array([r[2] for r in rows if r[0] == planner and r[1] == ok]) * 1e3
            if len(lever):
                print(f"{planner} success={ok}: n={len(lever)}, lever arm median {np.median(lever):.1f} mm, "
                      f"75th percentile {np.percentile(lever, 75):.1f} mm")


if __name__ == "__main__":
    main(sys.argv[1])
