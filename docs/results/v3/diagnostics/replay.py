"""What the diagnostics scripts beside this file share: the executed trials of `gpnet protocol`
results.json files, each with its object back on its rest pose in a RobotCell.

(A script run as `python docs/results/v3/diagnostics/X.py` finds this module beside it.)
"""
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gpnet_ros.objects.loaders import load_object_spec, parse_object_spec
from gpnet_ros.sim.robot_world import RobotCell


def random_urdf(name: str, cache: Path):
    """The ObjectModel of pybullet_data's random_urdfs/<name> (built into ``cache``/objects)."""
    return load_object_spec(*parse_object_spec(f"pybullet_data/random_urdfs/{name}/{name}.urdf"),
                            cache / "objects")


def executed_trials(cell: RobotCell, cache: Path, paths: list[str]) -> Iterator[tuple[str, dict, object,
                                                                                     np.ndarray, np.ndarray]]:
    """(planner, trial record, model, T_world_model at rest, T_world_grasp) for every trial of
    ``paths`` that executed a grasp; the cell's scene is reset to the trial's first attempt
    (reset_scene is a function of object and seed)."""
    for path in paths:
        for planner, trials in json.loads(Path(path).read_text())["trials"].items():
            for t in trials:
                if not t.get("grasp_camera") or t["reason"].startswith("planner"):
                    continue
                model = random_urdf(t["object"], cache)
                T_wm = cell.reset_scene(model, t["seed"])
                yield planner, t, model, T_wm, cell.config.camera.matrix() @ np.asarray(t["grasp_camera"])
