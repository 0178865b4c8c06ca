"""Clutter removal in simulation (in process, no ROS): the benchmark of VGN / GIGA.

One round: N objects are put on the table (:mod:`gpnet_ros.sim.clutter`: a pile or a packed
row). Then, attempt after attempt, the camera cloud is segmented into objects, grasps are
planned for every object with the other objects' points as obstacles
(``PlanRequest.obstacles``), all of them ranked together by score, and the executor runs the
best one with a motion plan (``GraspExecutor``: approach, close, lift, back to the start). An
attempt succeeds when an object is still held at the end; that object is then taken out of
the scene (dropped outside the table). A round ends when the table is clear, when the planner
finds nothing, or after ``max_failures`` failures in a row.

Figures (per round and overall): grasp success rate = successes / attempts, declutter rate =
objects removed / objects placed (those that came to rest on the table).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from gpnet_ros.eval.grasp_protocol import DEFAULT_EXEC_CONFIG, CellRobot, camera_to_base
from gpnet_ros.planning.registry import PlanRequest, plan_grasps
from gpnet_ros.segmentation.tabletop import segment_tabletop
from gpnet_ros.sim.clutter import ClutterScene
from gpnet_ros.sim.robot_world import RobotCell
from gpnet_ros.trajectories.grasp_execution import ExecutionConfig, GraspExecutor

#: Layouts of :class:`ClutterScene`.
LAYOUTS = ("pile", "packed")


@dataclass
class Attempt:
    """One grasp attempt: the object removed ('' when none), outcome, reason, times (s)."""

    attempt: int
    success: bool
    reason: str
    removed: str = ""
    objects_seen: int = 0
    candidates: int = 0
    planning_s: float = 0.0
    execution_s: float = 0.0


@dataclass
class Round:
    """One round: the objects placed (at rest on the table), the attempts, why it ended."""

    round: int
    seed: int
    layout: str
    placed: list[str]
    attempts: list[Attempt] = field(default_factory=list)
    end: str = ""

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def removed(self) -> int:
        return sum(bool(a.removed) for a in self.attempts)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(successes=self.successes, removed=self.removed,
                 grasp_success_rate=self.successes / max(len(self.attempts), 1),
                 declutter_rate=self.removed / max(len(self.placed), 1))
        return d


class _SceneRobot(CellRobot):
    """The cell as the executor's Robot; "holding" is any scene object between both fingers."""

    def __init__(self, cell: RobotCell, scene: ClutterScene) -> None:
        super().__init__(cell, lambda traj, should_stop=None: cell.follow(traj, should_stop))
        self.scene = scene

    def holding(self) -> bool:
        return self.scene.held() is not None


def plan_scene(planner, cloud: np.ndarray, seed: int, max_grasps: int = 10) -> tuple[list, int, str]:
    """Grasps for every object of ``cloud`` (camera frame), each planned with the other objects
    as obstacles, ranked together best first: ([(score, T_camera_grasp, width), ...], objects
    seen, why there are none ('' when there are))."""
    seg = segment_tabletop(cloud)
    if not seg.ok:
        return [], 0, f"segmentation: {seg.reason}"
    ranked = []
    for obj in seg.objects:
        others = [o.points for o in seg.objects if o.id != obj.id]
        result = plan_grasps(planner, PlanRequest(points=obj.points, table_plane=seg.plane, max_grasps=max_grasps,
                                                  frame="camera", seed=seed + obj.id,
                                                  obstacles=np.concatenate(others) if others else None))
        g = result.grasps
        ranked += [(float(s), M, float(w)) for s, M, w in zip(g.scores, g.poses.matrices(), g.poses.widths,
                                                             strict=True)]
    ranked.sort(key=lambda c: -c[0])
    return ranked, len(seg.objects), "" if ranked else "the planner found no grasp on any object"


def run_round(cell: RobotCell, models: list, planner, round_index: int, seed: int, layout: str = "pile",
              max_failures: int = 2, exec_config: ExecutionConfig = DEFAULT_EXEC_CONFIG,
              depth_noise_std: float = 0.001, on_attempt=None) -> Round:
    """One round of clutter removal (see the module docstring). ``on_attempt(round, attempt)``
    is called after every attempt (for progress lines)."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    scene = ClutterScene(cell)
    (scene.pile if layout == "pile" else scene.packed)(models, seed)
    rec = Round(round_index, seed, layout, [o.name for o in scene.on_table()])
    for o in [o for o in scene.objects if o not in scene.on_table()]:
        scene.remove(o)                              # fell off while the scene was built
    rng = np.random.default_rng(seed)
    T_bc = camera_to_base(cell)
    failures = 0
    executor = GraspExecutor(_SceneRobot(cell, scene), exec_config)
    while True:
        if not scene.on_table():
            rec.end = "table clear"
            break
        t0 = time.perf_counter()
        cands, seen, why = plan_scene(planner, cell.render_cloud(depth_noise_std, rng), seed + len(rec.attempts))
        attempt = Attempt(len(rec.attempts), False, why, objects_seen=seen, candidates=len(cands),
                          planning_s=time.perf_counter() - t0)
        if not cands:                                # not an attempt: nothing to try
            rec.end = why
            break
        t1 = time.perf_counter()
        res = executor.execute([(T_bc @ M, w) for _, M, w in cands])
        attempt.execution_s = time.perf_counter() - t1
        held = scene.held()
        if res.success and held is not None:
            attempt.success, attempt.reason, attempt.removed = True, "", held.name
            scene.remove(held)                       # dropped outside the table
            failures = 0
        else:
            attempt.reason = res.reason or "not holding an object at the end"
            failures += 1
        cell.reset_robot(cell.q_home)               # open, at the start, for the next attempt
        scene.settle(max_steps=600)
        for o in [o for o in scene.objects if o not in scene.on_table()]:
            scene.remove(o)                          # knocked off the table: gone, not removed
        rec.attempts.append(attempt)
        if on_attempt is not None:
            on_attempt(rec, attempt)
        if failures >= max_failures:
            rec.end = f"{max_failures} failures in a row"
            break
    scene.clear()
    return rec


def summarize(rounds: list[Round]) -> dict:
    """Overall figures: attempts, successes, grasp success rate, placed, removed, declutter rate."""
    attempts = sum(len(r.attempts) for r in rounds)
    successes = sum(r.successes for r in rounds)
    placed = sum(len(r.placed) for r in rounds)
    removed = sum(r.removed for r in rounds)
    return {"rounds": len(rounds), "attempts": attempts, "successes": successes,
            "grasp_success_rate": successes / max(attempts, 1), "placed": placed, "removed": removed,
            "declutter_rate": removed / max(placed, 1)}
