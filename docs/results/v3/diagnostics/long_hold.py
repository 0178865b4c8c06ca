"""Would a label trial that holds as long as the cell tell the cell's lost grasps apart? (issue 32)

The label trial (sim/trial.py, the settings `gpnet eval` scores with) lifts 0.1 m in 0.3 s,
shakes, and holds for 0.1 s. The cell carries a grasped object for 4-6 s (a 0.32 m lift, then the
return), and its failures slide in the first 0.2-0.7 s of the lift and fall later
(docs/CELL_PARAMETERS.md). For every executed grasp of `gpnet protocol` results.json files
(random_urdfs objects), this re-creates the rest pose (cell.reset_scene is a function of object
and seed), runs the recorded grasp in the label trial with its default hold and with a hold of
HOLD seconds (the time the cell carries an object, not a fitted value), and counts agreement with
the cell's outcome. Only the hold changes; the labels of labels/ were made with the default.
Usage: .venv/bin/python docs/results/v3/diagnostics/long_hold.py [close_speed=V] RESULTS.json [...]
``close_speed=V``: the label trial's fingers close at V m/s each instead of GripperSpec's 0.1
(for cell runs made at another speed, docs/results/v3/closing_speed/). At the end, per planner,
the agreement of cell and label trial: trials where the cell held exactly when the label trial
says SUCCESS.
"""
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

from replay import executed_trials

from gpnet_ros.eval.grasp_protocol import label_trial
from gpnet_ros.sim.robot_world import RobotCell
from gpnet_ros.sim.trial import TrialConfig
from gpnet_ros.sim.world import TrialWorld

HOLD = 4.0   # s: the cell carries an object 4-6 s (lift and return)


def main(args: list[str]) -> None:
    speeds = [float(a.split("=", 1)[1]) for a in args if a.startswith("close_speed=")]
    paths = [a for a in args if not a.startswith("close_speed=")]
    cache = Path(tempfile.mkdtemp())
    table: dict[str, dict[tuple[bool, str], int]] = {}
    with RobotCell(cache_dir=cache) as cell:
        spec = replace(cell.config.gripper, close_speed=speeds[-1]) if speeds else cell.config.gripper
        with TrialWorld(spec, cache_dir=cache, pad_friction=cell.config.pad_friction) as world:
            run(cell, world, cache, paths, table)
    report(table)


def run(cell: RobotCell, world: TrialWorld, cache: Path, paths: list[str],
        table: dict[str, dict[tuple[bool, str], int]]) -> None:
    """Every executed trial of ``paths`` in both label trials; counts into ``table``."""
    configs = (TrialConfig.for_predictions(), replace(TrialConfig.for_predictions(), hold_duration=HOLD))
    for planner, t, model, T_wm, T_wg in executed_trials(cell, cache, paths):
        short, long = (label_trial(world, model, T_wm, T_wg, 0.085, config) for config in configs)
        counts = table.setdefault(planner, {})
        for key in ((t["success"], f"default {short}"), (t["success"], f"hold {long}")):
            counts[key] = counts.get(key, 0) + 1
        cell_says = "held" if t["success"] else t["reason"]
        print(f"{planner} {t['object']} trial {t['trial']}: cell {cell_says}; label trial {short}, "
              f"held {HOLD:.0f} s {long}", flush=True)


def report(table: dict[str, dict[tuple[bool, str], int]]) -> None:
    for planner, counts in table.items():
        print(f"\n{planner}: label verdict by the cell's outcome (held / failed)")
        for what in sorted({k for _, k in counts}):
            print(f"  {what}: {counts.get((True, what), 0)} / {counts.get((False, what), 0)}")
        for hold in ("default", "hold"):
            n = sum(v for (_, k), v in counts.items() if k.startswith(hold + " "))
            agree = sum(v for (held, k), v in counts.items()
                        if k.startswith(hold + " ") and held == (k == f"{hold} SUCCESS"))
            print(f"  agreement, {hold}: {agree}/{n}")


if __name__ == "__main__":
    main(sys.argv[1:])
