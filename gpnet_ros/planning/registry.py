"""Planner interface, the shared request/response path, and the registry of planners by name.

A planner sees an object cloud in the OBJECT FRAME (docs/ARCHITECTURE.md: origin on the table under the
object's centre, z up, metres) and returns scored grasps in that frame. ``plan_grasps`` does
what every caller (grasp_server, evaluation harness, CLI) needs around it: input checks,
bounded size, the move into the object frame and back, NMS, best-first order, ``max_grasps``.
"""
from __future__ import annotations

import enum
import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.gripper.checks import GripperChecks
from gpnet_ros.planning.nms import NMS_ANGLE, NMS_DISTANCE, GraspSelection, nms
from gpnet_ros.segmentation.scene_objects import plane_frame

log = logging.getLogger(__name__)

#: Clouds larger than this are randomly subsampled (seeded) before planning.
MAX_POINTS = 20000
#: Half-size of the region around the object frame origin planners work in, metres
#: (GPNet's anchor cube: |x|, |y| < 0.11, 0 <= z < 0.22); farther clouds are rejected.
WORKSPACE_HALF_EXTENT = 0.25


class PlanStatus(enum.Enum):
    OK = "ok"
    EMPTY_INPUT = "empty input"
    BAD_FORMAT = "bad format"
    OUT_OF_WORKSPACE = "out of workspace"
    NO_GRASPS = "no grasps"
    INTERNAL_ERROR = "internal error"
    NO_TRANSFORM = "no transform"


class Planner(Protocol):
    """``plan(points (N,3) object frame, rng) -> GraspSet`` in the object frame (any order).
    When the request names the sensor's position, ``plan_grasps`` passes it as the keyword
    ``viewpoint`` ((3,), object frame); a planner that takes none is called without it."""

    name: str

    def plan(self, points: np.ndarray, rng: np.random.Generator) -> GraspSet: ...


@dataclass(frozen=True)
class PlanRequest:
    """points: (N, 3) in ``frame`` (metres). The table: ``table_plane`` (a, b, c, d) in ``frame``
    with its unit normal pointing away from the table (from segmentation: any frame, a camera's
    included), or, when that is None, the plane z = ``table_height`` of a z-up ``frame``.
    ``obstacles``: (K, 3) points of the rest of the scene in ``frame`` (the other objects of a
    cluttered table): a grasp whose open gripper would hold more than a couple of them is dropped,
    whichever planner proposed it. ``viewpoint``: the sensor's position (3,) in ``frame`` (the
    origin for a cloud in a depth camera's own frame), or None where it is not known: the
    planners' gripper checks then also keep the fingers out of the space the object hides from
    the sensor (gpnet_ros.gripper.checks.GripperChecks.shadow)."""

    points: np.ndarray
    table_height: float = 0.0
    table_plane: np.ndarray | None = None
    max_grasps: int = 20
    frame: str = "world"
    seed: int = 0
    nms_distance: float = NMS_DISTANCE
    nms_angle: float = NMS_ANGLE
    obstacles: np.ndarray | None = None
    viewpoint: np.ndarray | None = None


@dataclass(frozen=True)
class PlanResult:
    grasps: GraspSet  # best first, in the request's frame
    status: PlanStatus
    message: str = ""
    T_frame_object: np.ndarray = field(default_factory=lambda: np.eye(4))
    timings_s: dict = field(default_factory=dict)  # prepare / planner / nms, seconds (when planning ran)
    planner_stats: dict = field(default_factory=dict)  # the planner's own stages and counts (GraspSet.stats)


def object_frame(points: np.ndarray, table_height: float = 0.0, table_plane: np.ndarray | None = None) -> np.ndarray:
    """T_frame_object (4, 4): origin on the table plane under the cloud's centroid, z along the
    plane's normal (the frame's z without a plane), x the frame's x made orthogonal to it."""
    T = np.eye(4)
    centre = points.mean(axis=0)
    if table_plane is None:
        T[:3, 3] = (centre[0], centre[1], table_height)
        return T
    return plane_frame(table_plane, centre)


def plan_grasps(planner: Planner, request: PlanRequest) -> PlanResult:
    """Validate, move to the object frame, plan, NMS, move back. Never raises on bad input."""
    return plan_grasps_many(planner, [request])[0]


def plan_grasps_many(planner: Planner, requests: list[PlanRequest]) -> list[PlanResult]:
    """:func:`plan_grasps` for several requests (a scene's objects); a planner with a
    ``plan_many`` (GPNet: one batched pass of its backbone) plans them in one call. Each result
    is the one its request gets alone. Never raises on bad input."""
    prepared = [_prepare(planner, r) for r in requests]
    calls = [p for p in prepared if isinstance(p, _Prepared)]
    t0 = time.perf_counter()
    try:
        if len(calls) > 1 and hasattr(planner, "plan_many"):
            raws = planner.plan_many([(p.local, p.rng, p.kwargs.get("viewpoint"), p.kwargs.get("selection"))
                                      for p in calls])
            share = (time.perf_counter() - t0) / len(calls)
            for p, raw in zip(calls, raws, strict=True):
                p.raw, p.planner_s = raw, share
        else:
            for p in calls:
                t = time.perf_counter()
                p.raw = planner.plan(p.local, p.rng, **p.kwargs)
                p.planner_s = time.perf_counter() - t
    except Exception as exc:  # a planner bug must not take the caller down
        log.exception("planner %s failed", getattr(planner, "name", planner))
        return [p if isinstance(p, PlanResult) else
                PlanResult(GraspSet.empty(p.request.frame), PlanStatus.INTERNAL_ERROR, f"planner failed: {exc}", p.T)
                for p in prepared]
    return [p if isinstance(p, PlanResult) else _finish(p) for p in prepared]


@dataclass
class _Prepared:
    """A request checked and moved into the object frame, ready for the planner."""

    request: PlanRequest
    local: np.ndarray
    rng: np.random.Generator
    T: np.ndarray
    obstacles: np.ndarray | None
    kwargs: dict
    prepare_s: float
    raw: GraspSet | None = None
    planner_s: float = 0.0


def _prepare(planner: Planner, request: PlanRequest) -> _Prepared | PlanResult:
    """The request checked and in the object frame, or the PlanResult that says why not."""
    t_start = time.perf_counter()
    empty = GraspSet.empty(request.frame)
    pts = np.asarray(request.points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        return PlanResult(empty, PlanStatus.BAD_FORMAT, f"points must be (N, 3), got {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return PlanResult(empty, PlanStatus.EMPTY_INPUT, "cloud has no finite points")
    rng = np.random.default_rng(request.seed)
    if len(pts) > MAX_POINTS:
        pts = pts[rng.choice(len(pts), MAX_POINTS, replace=False)]
    if request.table_plane is not None:
        plane = np.asarray(request.table_plane, dtype=float)
        if plane.shape != (4,) or not np.all(np.isfinite(plane)) or np.linalg.norm(plane[:3]) < 1e-9:
            return PlanResult(empty, PlanStatus.BAD_FORMAT, f"table plane must be 4 finite numbers with a "
                                                            f"non-zero normal, got {plane.tolist()}")
    viewpoint = None
    if request.viewpoint is not None:
        viewpoint = np.asarray(request.viewpoint, dtype=float).reshape(-1)
        if viewpoint.shape != (3,) or not np.all(np.isfinite(viewpoint)):
            return PlanResult(empty, PlanStatus.BAD_FORMAT,
                              f"viewpoint must be 3 finite numbers, got {viewpoint.tolist()}")
    T = object_frame(pts, request.table_height, request.table_plane)
    local = (pts - T[:3, 3]) @ T[:3, :3]
    extent = np.abs(local).max()
    if extent > WORKSPACE_HALF_EXTENT or local[:, 2].min() < -0.05:
        return PlanResult(empty, PlanStatus.OUT_OF_WORKSPACE,
                          f"cloud spans {extent:.2f} m from its base point (limit {WORKSPACE_HALF_EXTENT} m) "
                          "or lies under the table: segment the object first", T)
    obstacles = _local_obstacles(request.obstacles, T)
    kwargs: dict = {}
    if viewpoint is not None and _takes(planner, "viewpoint"):
        kwargs["viewpoint"] = (viewpoint - T[:3, 3]) @ T[:3, :3]
    if _takes(planner, "selection"):
        kwargs["selection"] = GraspSelection(request.nms_distance, request.nms_angle, request.max_grasps,
                                             None if obstacles is None else _obstacle_mask(obstacles))
    return _Prepared(request, local, rng, T, obstacles, kwargs, time.perf_counter() - t_start)


def _finish(p: _Prepared) -> PlanResult:
    """Obstacles, NMS and the move back into the request's frame of one planned request."""
    request, T = p.request, p.T
    t1 = time.perf_counter()
    stats = dict(p.raw.stats)
    raw, blocked = _clear_of_obstacles(p.raw, p.obstacles)
    if blocked is not None:
        stats["obstacle_rejected"] = blocked
    t_obs = time.perf_counter()
    kept = nms(raw, request.nms_distance, request.nms_angle, max_keep=request.max_grasps)
    t2 = time.perf_counter()
    timings = {"prepare": p.prepare_s, "planner": p.planner_s, "nms": t2 - t_obs}
    if blocked is not None:
        timings["obstacles"] = t_obs - t1
    if len(kept) == 0:
        why = ("every grasp the planner found would hit the rest of the scene" if blocked
               else "no grasp survived the planner's filters")
        return PlanResult(GraspSet.empty(request.frame), PlanStatus.NO_GRASPS, why, T, timings, stats)
    return PlanResult(kept.transformed(T, request.frame), PlanStatus.OK, "", T, timings, stats)


def _takes(planner: Planner, keyword: str) -> bool:
    """Whether ``planner.plan`` takes the optional keyword (``viewpoint``, ``selection``)."""
    import inspect

    try:
        return keyword in inspect.signature(planner.plan).parameters
    except (TypeError, ValueError):
        return False


#: Obstacle points farther than this from the object frame's origin cannot touch a gripper at
#: one of its grasps or on its way in (the anchor cube's half-extent plus the gripper's reach,
#: 0.35 m, plus the approach sweep of the checks :func:`_obstacle_mask` runs), metres.
OBSTACLE_RADIUS = 0.35 + GripperChecks().approach_sweep


def _local_obstacles(obstacles: np.ndarray | None, T: np.ndarray) -> np.ndarray | None:
    """The request's obstacle points (request frame) that could touch a gripper, in the object
    frame (K, 3); None when the request has none."""
    if obstacles is None:
        return None
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    local = (obs[np.all(np.isfinite(obs), axis=1)] - T[:3, 3]) @ T[:3, :3]
    return local[np.linalg.norm(local, axis=1) < OBSTACLE_RADIUS]


def _obstacle_mask(local: np.ndarray) -> Callable[[GraspSet], np.ndarray]:
    """bool (G,) per grasp (object frame): its gripper is clear of the points ``local``."""
    def clear(grasps: GraspSet) -> np.ndarray:
        if len(local) == 0:
            return np.ones(len(grasps), dtype=bool)
        return GripperChecks().clear_of_points(local, grasps)

    return clear


def _clear_of_obstacles(grasps: GraspSet, local: np.ndarray | None) -> tuple[GraspSet, int | None]:
    """(the grasps (object frame) whose gripper is clear of the obstacles ``local`` (object
    frame, :func:`_local_obstacles`), how many were dropped); (grasps, None) when there are no
    obstacles to check."""
    if local is None or len(grasps) == 0:
        return grasps, None
    ok = _obstacle_mask(local)(grasps)
    return grasps.subset(np.flatnonzero(ok)), int((~ok).sum())


def available_planners(model_path: str | None = None, device: str = "cpu",
                       naive_model_path: str | None = None) -> dict[str, Callable[[], Planner]]:
    """Planner factories by name (imports are lazy so a missing optional dependency only
    affects its own planner). ``model_path``: a GPNet checkpoint for ``gpnet`` and
    ``gpnet_table_only`` (the gpnet planner with the table check alone, not the cloud checks;
    None: the shipped model); ``naive_model_path``: the same for ``gpnet_naive``; ``device``:
    cpu, cuda or auto (cuda when available) for the GPNet planners."""
    from gpnet_ros.planning.random_planner import RandomPlanner

    def torch_device() -> str:
        if device == "auto":
            import torch

            return "cuda" if torch.cuda.is_available() else "cpu"
        return device

    def gpnet():
        from gpnet_ros.planning.gpnet_planner import GPNetPlanner

        return GPNetPlanner.from_checkpoint(model_path or None, device=torch_device())

    def gpnet_naive():
        from gpnet_ros.planning.gpnet_planner import GPNetPlanner

        return GPNetPlanner.from_checkpoint(naive_model_path or None, naive=True, device=torch_device())

    def gpnet_table_only():
        from gpnet_ros.planning.gpnet_planner import GPNetPlanner

        return GPNetPlanner.from_checkpoint(model_path or None, device=torch_device(), checks="table", min_keep=20,
                                            name="gpnet_table_only")

    planners: dict[str, Callable[[], Planner]] = {"random": RandomPlanner, "gpnet": gpnet, "gpnet_naive": gpnet_naive,
                                                  "gpnet_table_only": gpnet_table_only}
    try:
        from gpnet_ros.planning.antipodal_planner import AntipodalPlanner

        planners["antipodal"] = AntipodalPlanner
    except ImportError as exc:  # open3d missing
        log.warning("antipodal planner unavailable: %s", exc)
    return planners
