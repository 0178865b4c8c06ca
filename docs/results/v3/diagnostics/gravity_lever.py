"""Does the torque of gravity about the closing axis tell held grasps from lost ones? (issue 32)

Point contacts without torsional friction (the default cell and the label trial) cannot resist
a torque about the line through the two contacts, the closing axis x of the grasp frame. Gravity
on the object's centre of mass p, with the grasp centre c, gives the torque m g * lever about
it, lever = |x . ((p - c) x z_world)| (m): the horizontal distance of the centre of mass from
the vertical plane through the closing axis.

For every executed trial of a `gpnet protocol` results.json (random_urdfs objects) this re-creates
the rest pose of the first attempt (cell.reset_scene is a function of object and seed), puts the
recorded grasp (camera frame) into the world and prints the lever with the true centre of mass
and with the centroid of the segmented cloud that the planner saw (what a planner could rank
by), and the larger angle between the closing axis and the object's surface normal where rays
along the axis from either side (60 mm out) first meet the object (the friction cone's
margin: pads have friction 1, so mu is the object's, e.g. 0.4-0.8 or 22-39 deg for procedural
objects). Then per planner the lever's median over held grasps and over slipped/dropped ones, and the
share of those failures among grasps above and below the held grasps' median.
Usage: .venv/bin/python docs/results/v3/diagnostics/gravity_lever.py RESULTS.json [RESULTS.json ...]
"""
import sys
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
from replay import executed_trials

from gpnet_ros.segmentation.tabletop import segment_tabletop
from gpnet_ros.sim.robot_world import RobotCell

DEPTH_NOISE = 0.001   # as gpnet protocol's default


def lever(T_wg: np.ndarray, p_w: np.ndarray) -> float:
    """Horizontal distance (m) of p_w from the vertical plane through the grasp's closing axis."""
    x, c = T_wg[:3, 0], T_wg[:3, 3]
    return float(abs(x @ np.cross(p_w - c, np.array([0.0, 0.0, 1.0]))))


def normal_angle(cell: RobotCell, T_wg: np.ndarray, reach: float = 0.06) -> float:
    """Larger angle (deg) between the closing axis and the surface normal at the two points where
    rays from c -/+ reach * x towards the grasp centre c first hit the object; nan on a miss."""
    x, c = T_wg[:3, 0], T_wg[:3, 3]
    hits = p.rayTestBatch([list(c - reach * x), list(c + reach * x)], [list(c), list(c)],
                          physicsClientId=cell.client)
    angles = [np.degrees(np.arccos(min(1.0, abs(float(np.dot(h[4], x))))))
              for h in hits if h[0] == cell.world.object_id]
    return max(angles) if len(angles) == 2 else float("nan")


def levers(cell: RobotCell, T_wm: np.ndarray, T_wg: np.ndarray, seed: int) -> tuple[float, float, float]:
    """(true centre of mass lever, visible centroid lever, normal angle) of one trial's grasp,
    with the object at rest at ``T_wm`` in ``cell`` (the trial's cloud is rendered again)."""
    T_wc = cell.config.camera.matrix()
    cloud = cell.render_cloud(DEPTH_NOISE, np.random.default_rng(seed))
    seg = segment_tabletop(cloud)
    seen = T_wc[:3, :3] @ seg.object_points.mean(axis=0) + T_wc[:3, 3] if seg.ok else T_wm[:3, 3]
    return lever(T_wg, T_wm[:3, 3]), lever(T_wg, seen), normal_angle(cell, T_wg)


def main(paths: list[str]) -> None:
    cache = Path(tempfile.mkdtemp())
    rows: dict[str, list[tuple[bool, str, float, float, float]]] = {}
    with RobotCell(cache_dir=cache) as cell:
        for planner, t, _, T_wm, T_wg in executed_trials(cell, cache, paths):
            true_l, seen_l, angle = levers(cell, T_wm, T_wg, t["seed"])
            lost = "slipped" in t["reason"] or "dropped" in t["reason"]
            why = "lost" if lost else t["reason"]
            rows.setdefault(planner, []).append((t["success"], why, true_l, seen_l, angle))
            print(f"{planner} {t['object']} trial {t['trial']}: {'held' if t['success'] else t['reason']}; "
                  f"lever {1000 * true_l:.1f} mm (visible centroid {1000 * seen_l:.1f} mm), "
                  f"normal angle {angle:.1f} deg", flush=True)
    for planner, r in rows.items():
        values = np.array([row[2:] for row in r], dtype=float)
        ok = np.array([row[0] for row in r])
        lost_mask = np.array([row[1] == "lost" for row in r])
        print(f"\n{planner}: {ok.sum()} held, {lost_mask.sum()} slipped or dropped")
        for k, (what, unit, scale) in enumerate((("lever, true centre of mass", "mm", 1000),
                                                  ("lever, visible centroid", "mm", 1000),
                                                  ("normal angle", "deg", 1))):
            v = values[:, k]
            known = ~np.isnan(v)
            med = np.median(v[ok & known])
            above = known & (v > med)
            below = known & (v <= med)
            lost_med = np.median(v[lost_mask & known]) if (lost_mask & known).any() else float("nan")
            print(f"  {what}: median held {scale * med:.1f} {unit}, lost {scale * lost_med:.1f} {unit}; "
                  f"lost among grasps above the held median {lost_mask[above].sum()}/{above.sum()}, "
                  f"at or below {lost_mask[below].sum()}/{below.sum()}")


if __name__ == "__main__":
    main(sys.argv[1:])
