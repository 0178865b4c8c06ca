"""When and how held objects leave the gripper in the lift protocol (docs/CELL_PARAMETERS.md).

Re-runs the failed "slipped" / "dropped" trials of a `gpnet protocol` results.json (random_urdfs
objects, the shipped model, the default cell; the in-process protocol repeats exactly) and
follows the object in the TCP frame at every executed sample. For each trial it prints the
motion (lift or return) in which the object first moved 10 mm from where it sat in the grip at
the start of the lift, the time into that motion, the TCP's acceleration then (m/s^2, largest
over the 0.1 s before) and how far gravity had turned in the grasp frame since the lift (deg).
Usage: .venv/bin/python docs/results/v3/diagnostics/drops.py RESULTS.json [PLANNER] [all]
(e.g. docs/results/v3/protocol_odd/results.json -> drops_odd.txt). With ``all``, every executed
trial is re-run, held ones too, and each line also says how far the approach and the closing
moved the object from its rest pose before the lift (mm and deg), with the medians for held and
lost trials at the end.
"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from replay import random_urdf

from gpnet_ros.eval.grasp_protocol import run_trial
from gpnet_ros.planning.registry import available_planners
from gpnet_ros.sim.robot_world import RobotCell

MOVED = 0.010   # m: the object has left its grip


def follow_recording(cell: RobotCell, log: list):
    """cell.follow wrapped: every sample appends (motion index, t, TCP pose, object pose)."""
    inner = cell.follow
    count = {"motion": -1}

    def follow(traj, should_stop=None, on_sample=None):
        count["motion"] += 1
        k_motion = count["motion"]

        def sample(k):
            log.append((k_motion, k * cell.config.control_period, cell.tcp_pose(), cell.object_pose()))
            if on_sample is not None:
                on_sample(k)
        return inner(traj, should_stop, sample)
    return follow


def analyse(log: list, period: float) -> str:
    """The first sample after the grasp closed where the object moved MOVED in the TCP frame."""
    motions = sorted({m for m, *_ in log})
    if len(motions) < 3:
        return "fewer than 3 motions"
    lift_m = motions[2]                       # approach, grasp (straight line), lift, return
    rel = [(m, np.linalg.inv(T_tcp) @ T_obj) for m, _, T_tcp, T_obj in log]
    first = next(i for i, (m, _) in enumerate(rel) if m == lift_m)
    ref = rel[first][1]
    g0 = log[first][2][:3, :3].T @ np.array([0.0, 0.0, -1.0])
    pos = np.array([T[:3, 3] for _, _, T, _ in log])
    acc = np.zeros(len(pos))
    acc[1:-1] = np.linalg.norm(pos[2:] - 2 * pos[1:-1] + pos[:-2], axis=1) / period ** 2
    for i in range(first, len(rel)):
        m, R = rel[i]
        if np.linalg.norm(R[:3, 3] - ref[:3, 3]) > MOVED:
            start = next(j for j, (mm, _) in enumerate(rel) if mm == m)
            g = log[i][2][:3, :3].T @ np.array([0.0, 0.0, -1.0])
            turn = np.degrees(np.arccos(np.clip(g @ g0, -1, 1)))
            a = acc[max(first, i - int(0.1 / period)):i + 1].max()
            name = "lift" if m == lift_m else "return"
            return (f"left the grip in the {name}, {(i - start) * period:.2f} s into it; TCP accel "
                    f"{a:.2f} m/s^2, gravity turned {turn:.0f} deg in the grasp frame")
    return "never moved 10 mm in the TCP frame"


def pushed(log: list) -> tuple[float, float]:
    """(mm, deg) the object moved between the first executed sample (the arm still at home) and
    the start of the lift (the fingers closed)."""
    motions = sorted({m for m, *_ in log})
    if len(motions) < 3:
        return float("nan"), float("nan")
    T0 = log[0][3]
    T1 = next(T for m, _, _, T in log if m == motions[2])
    R = T0[:3, :3].T @ T1[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    return 1000 * float(np.linalg.norm(T1[:3, 3] - T0[:3, 3])), float(angle)


def main(path: str, planner_name: str = "gpnet", which: str = "lost") -> None:
    results = json.loads(Path(path).read_text())
    cache = Path(tempfile.mkdtemp())
    planner = available_planners()[planner_name]()
    with RobotCell(cache_dir=cache) as cell:
        period = cell.config.control_period
        moved: dict[str, list[tuple[float, float]]] = {"held": [], "lost": []}
        for t in results["trials"][planner_name]:
            lost = "slipped" in t["reason"] or "dropped" in t["reason"]
            if not (lost or (which == "all" and t["success"])):
                continue
            name = t["object"]
            model = random_urdf(name, cache)
            log: list = []
            original = cell.follow
            cell.follow = follow_recording(cell, log)
            try:
                rec, _ = run_trial(cell, model, planner, t["trial"], t["seed"])
            finally:
                cell.follow = original
            same = "same outcome" if rec.success == t["success"] and rec.reason == t["reason"] else \
                f"OTHER OUTCOME ({rec.reason or 'success'})"
            if which != "all":
                print(f"{name} trial {t['trial']} ({t['reason']}; rerun: {same}): {analyse(log, period)}")
                continue
            mm, deg = pushed(log)
            moved["lost" if lost else "held"].append((mm, deg))
            print(f"{name} trial {t['trial']} ({t['reason'] or 'held'}; rerun: {same}): moved {mm:.1f} mm, "
                  f"{deg:.1f} deg before the lift" + (f"; {analyse(log, period)}" if lost else ""), flush=True)
        for k, v in moved.items():
            if v:
                a = np.array(v)
                over = int(((a[:, 0] > 5) | (a[:, 1] > 5)).sum())
                print(f"{k}: {len(a)} trials, moved before the lift: median {np.median(a[:, 0]):.1f} mm, "
                      f"{np.median(a[:, 1]):.1f} deg; over 5 mm or 5 deg in {over}")


if __name__ == "__main__":
    main(*sys.argv[1:])
