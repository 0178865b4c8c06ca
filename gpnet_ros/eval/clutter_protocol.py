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

import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from gpnet_ros.eval.grasp_protocol import DEFAULT_EXEC_CONFIG, CellRobot, camera_to_base
from gpnet_ros.objects.model import CATEGORIES
from gpnet_ros.objects.procedural import generate_object
from gpnet_ros.objects.scaling import fit_for_clutter
from gpnet_ros.planning.scene import CLUTTER_NMS, SceneObjectPoints
from gpnet_ros.planning.scene import plan_scene as plan_objects
from gpnet_ros.segmentation.tabletop import segment_tabletop
from gpnet_ros.sim.clutter import SETTLE_STEPS, ClutterScene
from gpnet_ros.sim.robot_world import RobotCell
from gpnet_ros.trajectories.grasp_execution import ExecutionConfig, GraspExecutor

#: Seeds of the procedural objects of round r (seed s): ROUND_SEED_BASE + 100,000 (s mod 10) + 100 r + i,
#: far from any dataset's (datasets use seed * 1000 + i with small seeds).
ROUND_SEED_BASE = 7_000_000


def round_objects(round_index: int, n: int, seed: int) -> list[tuple[str, int]]:
    """(category, object seed) of the ``n`` objects of a round: categories drawn (seeded) from
    the paper's procedural categories, object seeds unseen by any dataset."""
    rng = np.random.default_rng([seed, round_index])
    cats = rng.choice(sorted(CATEGORIES), size=n, replace=True)
    return [(str(c), ROUND_SEED_BASE + 100_000 * (seed % 10) + 100 * round_index + i) for i, c in enumerate(cats)]


def round_models(round_index: int, n: int, seed: int, out_dir: Path, fit: bool = True) -> list:
    """The ObjectModels of :func:`round_objects`, written to ``out_dir``; with ``fit`` those
    too wide for the gripper in some rest pose are shrunk (:func:`fit_for_clutter`)."""
    models = [generate_object(c, s, out_dir) for c, s in round_objects(round_index, n, seed)]
    return [fit_for_clutter(m, out_dir) for m in models] if fit else models


@dataclass
class Attempt:
    """One grasp attempt: the object removed ('' when none), outcome, reason, times (s), and
    the object the executed grasp went for (``target``: the one whose centre of mass was nearest
    the grasp centre; '' when none was executed or, over ROS, not known)."""

    attempt: int
    success: bool
    reason: str
    removed: str = ""
    target: str = ""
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
    #: per attempt, what its picture shows: cloud_camera (N, 3), grasp_camera (4, 4), width, and
    #: image_rgb / image_k when a colour image was taken (not written to results.json)
    pictures: list[dict] = field(default_factory=list, repr=False)

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def removed(self) -> int:
        return sum(bool(a.removed) for a in self.attempts)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("pictures")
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
    as obstacles, ranked together best first (gpnet_ros.planning.scene, with CLUTTER_NMS; without
    the occlusion check, docs/DESIGN_NOTES.md):
    ([(score, T_camera_grasp, width), ...], objects seen, why there are none ('' when there are))."""
    seg = segment_tabletop(cloud)
    if not seg.ok:
        return [], 0, f"segmentation: {seg.reason}"
    plan = plan_objects(planner, [SceneObjectPoints(o.id, o.points) for o in seg.objects], seg.plane,
                        frame="camera", max_grasps=max_grasps, seed=seed, nms_distance=CLUTTER_NMS[0],
                        nms_angle=CLUTTER_NMS[1])   # no viewpoint: the occlusion check did not help here
    g = plan.grasps
    ranked = [(float(s), M, float(w)) for s, M, w in zip(g.scores, g.poses.matrices(), g.poses.widths, strict=True)]
    return ranked, len(seg.objects), "" if ranked else "the planner found no grasp on any object"


def run_round(cell: RobotCell, models: list, planner, round_index: int, seed: int, layout: str = "pile",
              max_failures: int = 2, exec_config: ExecutionConfig = DEFAULT_EXEC_CONFIG,
              depth_noise_std: float = 0.001, on_attempt=None) -> Round:
    """One round of clutter removal (see the module docstring). ``on_attempt(round, attempt)``
    is called after every attempt (for progress lines)."""
    scene = ClutterScene(cell)
    rec = Round(round_index, seed, layout, [o.name for o in scene.build(layout, models, seed)])
    rng = np.random.default_rng(seed)
    T_bc = camera_to_base(cell)
    T_wc = cell.config.camera.matrix()
    failures = 0
    executor = GraspExecutor(_SceneRobot(cell, scene), exec_config)
    while True:
        if not scene.on_table():
            rec.end = "table clear"
            break
        t0 = time.perf_counter()
        cloud = cell.render_cloud(depth_noise_std, rng)
        cands, seen, why = plan_scene(planner, cloud, seed + len(rec.attempts))
        attempt = Attempt(len(rec.attempts), False, why, objects_seen=seen, candidates=len(cands),
                          planning_s=time.perf_counter() - t0)
        if not cands:                                # not an attempt: nothing to try
            rec.end = why
            break
        t1 = time.perf_counter()
        centres = {o.name: scene.pose(o)[:3, 3] for o in scene.objects}
        res = executor.execute([(T_bc @ M, w) for _, M, w in cands])
        attempt.execution_s = time.perf_counter() - t1
        picture = {"cloud_camera": cloud}
        if res.grasp_index >= 0:
            picture.update(grasp_camera=cands[res.grasp_index][1], width=cands[res.grasp_index][2])
            attempt.target = nearest_object(centres, (T_wc @ cands[res.grasp_index][1])[:3, 3])
        held = scene.held()
        if res.success and held is not None:
            attempt.success, attempt.reason, attempt.removed = True, "", held.name
            scene.remove(held)                       # dropped outside the table
            failures = 0
        else:
            attempt.reason = res.reason or "not holding an object at the end"
            failures += 1
        cell.reset_robot(cell.q_home)               # open, at the start, for the next attempt
        scene.settle(max_steps=SETTLE_STEPS)
        scene.remove_fallen()                        # knocked off the table: gone, not removed
        rec.attempts.append(attempt)
        rec.pictures.append(picture)
        if on_attempt is not None:
            on_attempt(rec, attempt)
        if failures >= max_failures:
            rec.end = f"{max_failures} failures in a row"
            break
    scene.clear()
    return rec


def nearest_object(centres: dict[str, np.ndarray], point: np.ndarray) -> str:
    """The name whose centre (world, m) is nearest ``point``; '' when there are none."""
    return min(centres, key=lambda n: float(np.linalg.norm(centres[n] - point)), default="")


def category_of(name: str) -> str:
    """A procedural object's category from its name ('soda_can_7001203' and
    'bowl_7001202_x0.650' -> 'soda_can', 'bowl'); other names as they are."""
    m = re.match(r"^(.*?)_\d+(_x[\d.]+)?$", name)
    return m.group(1) if m else name


def by_category(rounds: list[Round]) -> dict[str, tuple[int, int]]:
    """{category: (successes, attempts)} over the attempts whose target is known."""
    out: dict[str, list[int]] = {}
    for r in rounds:
        for a in r.attempts:
            if a.target:
                c = out.setdefault(category_of(a.target), [0, 0])
                c[0] += int(a.success)
                c[1] += 1
    return {k: (v[0], v[1]) for k, v in sorted(out.items())}


def summarize(rounds: list[Round]) -> dict:
    """Overall figures: attempts, successes, grasp success rate, placed, removed, declutter rate,
    and [successes, attempts] by the category of the attempts' targets (where known)."""
    attempts = sum(len(r.attempts) for r in rounds)
    successes = sum(r.successes for r in rounds)
    placed = sum(len(r.placed) for r in rounds)
    removed = sum(r.removed for r in rounds)
    return {"rounds": len(rounds), "attempts": attempts, "successes": successes,
            "grasp_success_rate": successes / max(attempts, 1), "placed": placed, "removed": removed,
            "declutter_rate": removed / max(placed, 1),
            "by_category": {k: list(v) for k, v in by_category(rounds).items()}}
