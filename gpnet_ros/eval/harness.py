"""Evaluation harness: planners side by side on the same objects, views and seeds.

For every object (from a dataset split, or mesh/URDF files), every view (an object-frame
partial cloud) and every planner: ``plan_grasps`` (the same path grasp_server uses: object
frame from the cloud, NMS, best first, ``max_grasps``), then
  - rule-based success/coverage rate@k% against the object's positive ground truth (dataset
    objects only),
  - simulation success rate@k%: each predicted grasp as a physics trial with the dataset's
    gripper and trial code (gpnet_ros.sim.trial), object in its stable pose.
Per-object rates are means over views; reported rates are means over objects (the paper's
protocol), also broken down by category, and over the graspable objects alone (dataset
objects whose ground truth has a positive: no sampled grasp of the others survived a trial,
so every planner scores 0 there; the paper's test objects all have positives).
"""
from __future__ import annotations

import logging
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from gpnet_ros.core.grasp_frame import backed_off
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.core.progress import Progress
from gpnet_ros.core.rotations import quat_xyzw_to_rotation_batch
from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.data.storage import read_manifest, read_record
from gpnet_ros.eval.metrics import KS, rates_at_k, rule_based
from gpnet_ros.objects.model import ObjectModel
from gpnet_ros.planning.nms import NMS_ANGLE_DEG, NMS_DISTANCE
from gpnet_ros.planning.registry import Planner, PlanRequest, plan_grasps
from gpnet_ros.sim.trial import TRIAL_RESET, TrialConfig
from gpnet_ros.sim.world import StablePose

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalConfig:
    ks: tuple[int, ...] = KS
    max_distance: float = 0.025        # rule-based centre threshold, m (paper: 25 mm)
    max_angle_deg: float = 30.0        # rule-based orientation threshold (paper: 30 deg)
    rule: str = "euler"                # 'euler' (paper) or 'geodesic'
    views_per_object: int = 4
    max_grasps: int = 50               # predictions kept per view after NMS
    nms_distance: float = NMS_DISTANCE
    nms_angle_deg: float = NMS_ANGLE_DEG
    sim: bool = True
    seed: int = 0
    viewpoint: bool = True             # tell the planners where the camera was (the occlusion check)


@dataclass
class EvalObject:
    """One object to evaluate on: its model, resting pose, views (object frame) and, for
    dataset objects, its positive ground-truth grasps (object frame)."""

    name: str
    category: str
    model: ObjectModel
    stable: StablePose
    views: list[np.ndarray]
    gt_centres: np.ndarray | None = None
    gt_rotations: np.ndarray | None = None
    source: str = ""
    viewpoints: list[np.ndarray] | None = None  # each view's camera position (3,), object frame


def dataset_objects(root: Path, split: str = "test", views: int = 4) -> list[EvalObject]:
    """Objects of a dataset split, with their stored stable pose, first ``views`` views and
    positive ground truth."""
    from gpnet_ros.objects.model import read_object

    root = Path(root)
    manifest = read_manifest(root)
    out = []
    for entry in manifest["objects"]:
        if entry["split"] != split:
            continue
        rec = read_record(root / entry["file"], entry["sha256"])
        a = rec.arrays
        model = read_object((root / entry["object"]).resolve())
        stable = StablePose(model.name, int(rec.meta["seed"]), a["T_world_model"], a["T_world_object"])
        pos = a["grasp_labels"] == TrialLabel.SUCCESS
        rotations = quat_xyzw_to_rotation_batch(a["grasp_quats_xyzw"][pos].astype(float)).reshape(-1, 3, 3)
        centres = a["grasp_centres"][pos].astype(float)
        if "grasp_depths" in a:  # the TCP the trial reached, as planners report grasps
            centres = backed_off(centres, rotations, a["grasp_depths"][pos])
        n = min(views, rec.num_views)
        out.append(EvalObject(model.name, model.category, model, stable, [rec.view(v) for v in range(n)],
                              centres, rotations, source=str(root / entry["file"]),
                              viewpoints=[a["view_T_object_camera"][v][:3, 3].astype(float) for v in range(n)]))
    if not out:
        raise ValueError(f"dataset {root} has no objects in split '{split}'")
    return out


#: Seed of the validation and test views of a label set (fixed: every run sees the same views).
LABEL_VIEW_SEED = 20261220


def label_objects(labels: Path, objects: Path, split: str = "val", views: int = 4, camera=None) -> list[EvalObject]:
    """Objects of a split of a committed label set (gpnet_ros.data.labels), rebuilt into
    ``objects/<shard>/``, with their resting pose, positive ground truth and ``views`` views
    fixed by seed (:data:`LABEL_VIEW_SEED` and the object's name), rendered on first use and
    cached in ``objects/<shard>/views/``: noise-free, or through ``camera`` (a
    gpnet_ros.sim.depth_camera.CameraModel; cached under its name)."""
    from gpnet_ros.data.labels import (
        load_shard,
        object_rows,
        read_label_manifest,
        rebuild_objects,
        stable_pose,
        trialled_grasps,
    )
    from gpnet_ros.objects.model import read_object
    from gpnet_ros.sim.views import cached_views

    manifest = read_label_manifest(labels)
    out = []
    for shard in manifest["shards"]:
        folder = rebuild_objects(labels, shard["recipe"]["name"], Path(objects) / shard["recipe"]["name"], manifest)
        a = load_shard(labels, shard["recipe"]["name"], manifest)
        for k, name in enumerate(map(str, a["names"])):
            if a["splits"][k] != split:
                continue
            rows = object_rows(a, k)
            model = read_object(folder / f"{name}.json")
            stable = stable_pose(a, k)
            suffix = f"_{camera.name}" if camera is not None else ""
            clouds, eyes = cached_views(folder / "views" / f"{name}_{views}{suffix}.npz", name, LABEL_VIEW_SEED,
                                        model.mesh_path, stable.T_world_model, stable.T_world_object, views,
                                        sensor=camera)
            positives = trialled_grasps(a, rows).subset(np.flatnonzero(a["grasp_labels"][rows] == TrialLabel.SUCCESS))
            out.append(EvalObject(name, model.category, model, stable, clouds, positives.centres, positives.rotations,
                                  source=f"{labels}:{shard['recipe']['name']}", viewpoints=eyes))
    if not out:
        raise ValueError(f"label set {labels} has no objects in split '{split}'")
    return out


def file_objects(specs: list[str | Path], cache_dir: Path, views: int = 4, seed: int = 0,
                 camera=None) -> list[EvalObject]:
    """Objects given as mesh/URDF/object-JSON files, ``pybullet_data/<path>`` or ``category:seed``
    (:func:`~gpnet_ros.objects.loaders.parse_object_spec`, as ``gpnet protocol`` takes them):
    load, settle (seeded), render ``views`` views (through ``camera``, a CameraModel, when given).
    No ground truth. Raises FileNotFoundError / ValueError for a spec that names nothing."""
    from gpnet_ros.objects.loaders import load_object_spec, parse_object_spec
    from gpnet_ros.sim.views import render_views
    from gpnet_ros.sim.world import TrialWorld

    out = []
    for i, spec in enumerate(specs):
        path = str(spec)
        model = load_object_spec(*parse_object_spec(path), Path(cache_dir))
        with TrialWorld() as world:
            stable = world.settle(model, seed + i)
        rendered = render_views(model.mesh_path, stable.T_world_model, stable.T_world_object, views, seed + i,
                                sensor=camera)
        # user files have no category of their own: break results down per file instead
        category = model.category if model.category != "user" else f"{Path(path).name}"
        out.append(EvalObject(model.name, category, model, stable, [v.points for v in rendered], source=str(path),
                              viewpoints=[np.asarray(v.T_object_camera, dtype=float)[:3, 3] for v in rendered]))
    return out


@dataclass
class ViewResult:
    num_grasps: int
    latency_s: float
    status: str
    rule_success: dict[int, float] | None = None
    rule_coverage: dict[int, float] | None = None
    sim_success: dict[int, float] | None = None
    sim_labels: list[int] = field(default_factory=list)


def simulate(world, stable: StablePose, grasps: GraspSet) -> np.ndarray:
    """Trial labels (N,) of predicted grasps (object frame) on the object at ``stable``, with the
    dataset's gripper and trial code (width/contact checks off: predictions have no contacts)."""
    from gpnet_ros.sim.trial import run_trials

    if len(grasps) == 0:
        return np.zeros(0, dtype=np.uint8)
    return run_trials(world, stable, grasps.poses, TrialConfig.for_predictions()).labels


def evaluate(planners: dict[str, Planner], objects: list[EvalObject], config: EvalConfig = EvalConfig(),
             progress: bool = True) -> dict:
    """Run every planner on every view of every object; returns the results dictionary
    (per object, per category, overall; see :func:`summarise`)."""

    from gpnet_ros.sim.world import TrialWorld

    per_object: dict[str, dict[str, list[ViewResult]]] = {name: {} for name in planners}
    total = len(objects) * len(planners) * max(1, config.views_per_object)
    bar = Progress(total=total, desc="eval", unit="view", disable=not progress)
    for oi, obj in enumerate(objects):
        for name, planner in planners.items():
            # a world of its own per planner: with TRIAL_RESET 1 a trial's outcome depended on the
            # trials run before it in the same world (the contacts restoreState left behind), and a
            # shared world made one planner's figures depend on the planners before it; trials no
            # longer do (TrialWorld.restore_fresh), and a world per planner keeps it so whatever
            # a future trial leaves behind
            world = TrialWorld() if config.sim else None
            try:
                if world is not None:
                    world.load_object(obj.model)
                results = []
                for vi, points in enumerate(obj.views):
                    viewpoint = obj.viewpoints[vi] if config.viewpoint and obj.viewpoints else None
                    request = PlanRequest(points=points, table_height=0.0, max_grasps=config.max_grasps,
                                          frame="object", seed=config.seed * 100003 + oi * 101 + vi,
                                          nms_distance=config.nms_distance,
                                          nms_angle=float(np.deg2rad(config.nms_angle_deg)), viewpoint=viewpoint)
                    t0 = time.perf_counter()
                    res = plan_grasps(planner, request)
                    vr = ViewResult(len(res.grasps), time.perf_counter() - t0, res.status.value)
                    if obj.gt_centres is not None:
                        rb = rule_based(res.grasps, obj.gt_centres, obj.gt_rotations, config.ks, config.max_distance,
                                        float(np.deg2rad(config.max_angle_deg)), config.rule)
                        vr.rule_success, vr.rule_coverage = rb.success, rb.coverage
                    if world is not None:
                        labels = simulate(world, obj.stable, res.grasps)
                        vr.sim_labels = [int(v) for v in labels]
                        vr.sim_success = rates_at_k(labels == TrialLabel.SUCCESS, config.ks)
                    results.append(vr)
                    bar.update(1)
                per_object[name][obj.name] = results
            finally:
                if world is not None:
                    world.close()
    bar.close()
    return summarise(planners, objects, per_object, config)


def _mean_dicts(dicts: list[dict[int, float]]) -> dict[int, float] | None:
    dicts = [d for d in dicts if d is not None]
    if not dicts:
        return None
    return {k: float(np.mean([d[k] for d in dicts])) for k in dicts[0]}


def summarise(planners, objects: list[EvalObject], per_object, config: EvalConfig) -> dict:
    # trial_reset: how the trials started (gpnet_ros.sim.trial.TRIAL_RESET); runs that differ in it do not pair
    out = {"config": {**asdict(config), "trial_reset": TRIAL_RESET}, "planners": {}, "objects": [
        {"name": o.name, "category": o.category, "source": o.source, "views": len(o.views),
         "ground_truth_positives": None if o.gt_centres is None else int(len(o.gt_centres))} for o in objects]}
    categories = sorted({o.category for o in objects})
    for name, planner in planners.items():
        obj_rows = {}
        for o in objects:
            views = per_object[name][o.name]
            obj_rows[o.name] = {
                "category": o.category,
                "rule_success": _mean_dicts([v.rule_success for v in views]),
                "rule_coverage": _mean_dicts([v.rule_coverage for v in views]),
                "sim_success": _mean_dicts([v.sim_success for v in views]),
                "grasps_per_view": float(np.mean([v.num_grasps for v in views])) if views else 0.0,
                "statuses": sorted({v.status for v in views}),
            }
        latencies = [v.latency_s for o in objects for v in per_object[name][o.name]]

        def overall(rows):
            return {m: _mean_dicts([r[m] for r in rows]) for m in ("rule_success", "rule_coverage", "sim_success")}

        graspable = [obj_rows[o.name] for o in objects if o.gt_centres is None or len(o.gt_centres) > 0]
        out["planners"][name] = {
            "config": planner_config(planner),
            "overall": overall(list(obj_rows.values())),
            # the objects some grasp can lift: dataset objects whose sampled grasps include a success
            "overall_graspable": overall(graspable),
            "by_category": {c: overall([r for r in obj_rows.values() if r["category"] == c]) for c in categories},
            "per_object": obj_rows,
            "counts": {"objects": len(objects), "views": int(sum(len(o.views) for o in objects)),
                       "grasps_evaluated": int(sum(v.num_grasps for o in objects for v in per_object[name][o.name]))},
            "latency_median_s": statistics.median(latencies) if latencies else None,
        }
    return out


def planner_config(planner) -> dict:
    try:
        return {k: (v if isinstance(v, (int, float, str, bool, type(None))) else repr(v))
                for k, v in asdict(planner).items()}
    except TypeError:
        return {"repr": repr(planner)}
