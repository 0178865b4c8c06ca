"""Which part of the cell loses the grasps that the label trial holds (docs/CELL_PARAMETERS.md).

Re-runs the lost trials ("slipped" / "dropped") of `gpnet protocol` results.json files in cells
that differ from the default in one respect each, and says which of them hold then:

- ``base``: the cell the results were recorded in, the position-motor squeeze (each rerun
  should repeat the recorded outcome);
- ``torque``: once the fingers have stalled, they squeeze by TORQUE_CONTROL at the grip force,
  re-applied every physics step, as the label trial squeezes (sim/trial.py), instead of the
  capped position motor (``CellConfig.torque_squeeze``, the default since);
- ``iters20``: 20 solver iterations (the label trial's) instead of 50;
- ``dt960``: physics at 960 Hz (8 substeps per 120 Hz control period) instead of 240 Hz;
- ``position``: the capped position motor (the cell before the torque squeeze became its
  default, ``CellConfig(torque_squeeze=False)``);
- ``torque_coupled``: the torque squeeze with the fingers coupled (``coupled_fingers``).

``base`` and ``position`` are the same cell. The torque squeeze was first measured here with a
subclass of the cell, before it became ``CellConfig.torque_squeeze``; the built-in one gives
the same 21 of 31 (cell_variants_torque_builtin.txt).

For the ``base`` reruns it also says how the object left the grip: its displacement in the TCP
frame (+x closing axis, +z approach) and its rotation there, at the first sample where it had
moved 10 mm from where it sat at the start of the lift.

Usage: .venv/bin/python docs/results/v3/diagnostics/cell_variants.py [VARIANT,...] RESULTS.json ...
(VARIANTS default: base,torque,iters20,dt960; PLANNER gpnet).
"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from drops import follow_recording
from replay import random_urdf
from scipy.spatial.transform import Rotation

from gpnet_ros.eval.grasp_protocol import run_trial
from gpnet_ros.planning.registry import available_planners
from gpnet_ros.sim.robot_world import CellConfig, RobotCell

MOVED = 0.010   # m: the object has left its grip


VARIANTS = {
    "base": (RobotCell, CellConfig(torque_squeeze=False)),
    "torque": (RobotCell, CellConfig()),
    "iters20": (RobotCell, CellConfig(solver_iterations=20, torque_squeeze=False)),
    "dt960": (RobotCell, CellConfig(timestep=1.0 / 960.0, substeps=8, torque_squeeze=False)),
    "position": (RobotCell, CellConfig(torque_squeeze=False)),
    "torque_coupled": (RobotCell, CellConfig(coupled_fingers=True)),
}


def how_it_left(log: list) -> str:
    """Displacement (mm, TCP frame) and rotation (deg, axis in the TCP frame) of the object in
    the grip when it first moved MOVED from where it sat at the start of the lift."""
    motions = sorted({m for m, *_ in log})
    if len(motions) < 3:
        return "fewer than 3 motions"
    rel = [(m, np.linalg.inv(T_tcp) @ T_obj) for m, _, T_tcp, T_obj in log]
    first = next(i for i, (m, _) in enumerate(rel) if m == motions[2])
    ref = rel[first][1]
    for _, T in rel[first:]:
        d = T[:3, 3] - ref[:3, 3]
        if np.linalg.norm(d) > MOVED:
            rv = Rotation.from_matrix(T[:3, :3] @ ref[:3, :3].T).as_rotvec()
            ang = np.degrees(np.linalg.norm(rv))
            axis = rv / max(np.linalg.norm(rv), 1e-12)
            return (f"moved ({1e3 * d[0]:+.0f}, {1e3 * d[1]:+.0f}, {1e3 * d[2]:+.0f}) mm, turned {ang:.0f} deg "
                    f"about ({axis[0]:+.2f}, {axis[1]:+.2f}, {axis[2]:+.2f})")
    return "never moved 10 mm"


def main(args: list[str]) -> None:
    names = ["base", "torque", "iters20", "dt960"]
    if args and not args[0].endswith(".json"):
        names, args = args[0].split(","), args[1:]
    cache = Path(tempfile.mkdtemp())
    planner = available_planners()["gpnet"]()
    lost = [t for path in args for t in json.loads(Path(path).read_text())["trials"]["gpnet"]
            if "slipped" in t["reason"] or "dropped" in t["reason"]]
    held = {n: 0 for n in names}
    for name in names:
        cls, config = VARIANTS[name]
        with cls(config=config, cache_dir=cache) as cell:
            for t in lost:
                model = random_urdf(t["object"], cache)
                log: list = []
                original = cell.follow
                if name == "base":
                    cell.follow = follow_recording(cell, log)
                try:
                    rec, _ = run_trial(cell, model, planner, t["trial"], t["seed"])
                finally:
                    cell.follow = original
                held[name] += rec.success
                extra = f"; {how_it_left(log)}" if log and not rec.success else ""
                print(f"{name} {t['object']} trial {t['trial']} seed {t['seed']}: "
                      f"{'HELD' if rec.success else rec.reason}{extra}", flush=True)
    for name in names:
        print(f"{name}: {held[name]} of {len(lost)} lost trials held")


if __name__ == "__main__":
    main(sys.argv[1:])
