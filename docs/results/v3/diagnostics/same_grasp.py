"""Are the grasps that fail over ROS bad grasps, or executed differently? (docs/CELL_PARAMETERS.md)

For every trial of a `gpnet demo` results.json (random_urdfs objects), the grasp the ROS node
graph executed (its ``grasp_camera`` and ``width``) is executed again in process: the same
object on the same rest pose (``reset_scene`` is a function of object and seed), the same
GraspExecutor and ExecutionConfig as `gpnet protocol`, no planning. Prints both outcomes per
trial and the 2x2 count.
Usage: .venv/bin/python docs/results/v3/diagnostics/same_grasp.py RESULTS.json [PLANNER]
"""
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
from replay import random_urdf

from gpnet_ros.eval.grasp_protocol import DEFAULT_EXEC_CONFIG, CellRobot, camera_to_base
from gpnet_ros.sim.robot_world import RobotCell
from gpnet_ros.trajectories.grasp_execution import GraspExecutor


def execute_again(cell: RobotCell, model, seed: int, T_base_grasp: np.ndarray, width: float) -> tuple[bool, str]:
    """Execute one grasp on ``model`` at its rest pose for ``seed``; (held as the protocol judges
    it, the executor's reason)."""
    z0 = float(cell.reset_scene(model, seed)[2, 3])
    rise = {"max": 0.0}

    def follow(traj, should_stop=None):
        def on_sample(_k):
            rise["max"] = max(rise["max"], float(cell.object_pose()[2, 3] - z0))
        return cell.follow(traj, should_stop, on_sample)

    res = GraspExecutor(CellRobot(cell, follow), DEFAULT_EXEC_CONFIG).execute([(T_base_grasp, width)])
    ok = bool(res.success and rise["max"] >= 0.30)
    return ok, "held" if ok else res.reason or "rose too little"


def main(path: str, planner: str = "gpnet") -> None:
    cache = Path(tempfile.mkdtemp())
    counts: Counter = Counter()
    with RobotCell(cache_dir=cache) as cell:
        for t in json.loads(Path(path).read_text())["trials"][planner]:
            if not t.get("grasp_camera"):
                continue
            model = random_urdf(t["object"], cache)
            T = camera_to_base(cell) @ np.asarray(t["grasp_camera"])
            ok, why = execute_again(cell, model, t["seed"], T, float(t["width"]))
            counts[(t["success"], ok)] += 1
            print(f"{t['object']} trial {t['trial']} seed {t['seed']}: over ROS "
                  f"{'held' if t['success'] else t['reason']}; in process {why}", flush=True)
    print(f"both held {counts[(True, True)]}, only over ROS {counts[(True, False)]}, "
          f"only in process {counts[(False, True)]}, neither {counts[(False, False)]}")


if __name__ == "__main__":
    main(*sys.argv[1:])
