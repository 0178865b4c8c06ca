"""Dataset generation: one object at a time (settle, sample, score, trial, render, store), many
objects in parallel processes (or on a Ray cluster), resumable, with a manifest at the end.

Per object, following the paper's appendix "The Dataset Acquisition Framework":
  1. drop the object from a random pose onto the table, keep the resting pose (sim.world);
  2. antipodal contact pairs on the mesh, pitch angles, pairs too near the ground dropped
     (data.candidates);
  3. near-duplicates removed (centres within ``dedupe_distance`` and orientations within
     ``dedupe_angle``, jaw symmetry respected) BEFORE the trials, so trial time is spent on
     distinct grasps (the paper cleans up after annotation; the kept set is the same kind);
  4. grasp depth: the open gripper is backed away along its approach by the first of 0,
     ``depth_step``, ... ``max_depth`` that clears the table and the object (sim.trial
     .choose_depths; the contacts stay on the 37 mm pads); candidates that collide at every
     depth are dropped before any physics, and the first ``grasps_per_object`` of the others
     are kept (most sampled approaches only collide, docs/DESIGN_NOTES.md);
  5. Ferrari-Canny score per contact pair (core.ferrari_canny), shared by its pitch angles;
  6. one physics trial per grasp at its depth (sim.trial), label stored (TrialLabel);
  7. when ``views`` > 0, depth views from random hemisphere cameras, back-projected to object-frame clouds
     (data.views);
  8. one atomic .npz per object (data.storage). ``grasp_centres`` stay the contacts' midpoints
     (what the network regresses); ``grasp_depths`` holds each trial's depth.
All arrays are in the OBJECT frame (docs/ARCHITECTURE.md). Everything depends only on the seeds: an
interrupted run (even one killed with SIGKILL) resumes and ends with the same manifest as an
uninterrupted one, whatever the worker count or engine (processes or Ray). Every file is written
atomically; on resume a file that cannot be read, or that differs from the checksum an earlier
manifest gave it, is generated again. One run at a time writes to a dataset folder (a lock file).
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import math
import os
import socket
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from gpnet_ros import __version__
from gpnet_ros.core.atomic_io import atomic_write_text
from gpnet_ros.core.progress import Progress
from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.data.candidates import ContactPairs, GraspCandidates, remove_near_duplicates, sample_grasp_candidates
from gpnet_ros.data.ferrari_canny import ferrari_canny_batch
from gpnet_ros.data.storage import (
    FORMAT_VERSION,
    DatasetError,
    canonical_json,
    read_record,
    sha256_file,
    split_objects,
    write_manifest,
    write_record,
)
from gpnet_ros.sim.trial import TRIAL_RESET, TrialConfig

if TYPE_CHECKING:
    from gpnet_ros.objects.model import ObjectModel
    from gpnet_ros.sim.world import StablePose

log = logging.getLogger(__name__)
GENERATOR_VERSION = 2


@dataclass(frozen=True)
class GenerateConfig:
    """Parameters of the generator (recorded in the manifest)."""

    grasps_per_object: int = 2000   # trial-labelled candidates per object (after clean-up)
    pitch_per_pair: int = 4         # pitch angles sampled per antipodal contact pair
    pitch_half_range_deg: float = 90.0  # |phi| <= this: approaches from under the table are not tried
    oversample: float = 6.0         # contact pairs sampled = oversample * grasps / pitch_per_pair
    dedupe_distance: float = 0.004  # m
    dedupe_angle_deg: float = 10.0
    min_contact_height: float = 0.005  # m; pairs with a contact lower than this are dropped
    views: int = 0                  # stored views per object; 0: none (training renders them online)
    depth_noise_std: float = 0.0    # m, Gaussian, along the ray
    depth_step: float = 0.004       # m; grasp depths tried: 0, depth_step, ... max_depth
    max_depth: float = 0.016        # m; contacts stay >= 2.5 mm inside the 37 mm pads
    test_fraction: float = 0.2      # of each procedural category (random_urdfs: by index)
    val_fraction: float = 0.1
    seed: int = 0
    trial: TrialConfig = field(default_factory=TrialConfig)
    # category -> the opening (m) the label trial opens the jaws to before closing, in place of
    # the trial's own (width + open_margin): e.g. {bowl: 0.085}, the full stroke the executor and
    # the evaluation open to, so a rim pinch whose inner finger lands in the bowl is a COLLISION
    open_width_by_category: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The config as a manifest stores it; ``open_width_by_category`` only when set, so that
        the manifests of the sets made before it existed read back unchanged."""
        d = asdict(self)
        if not d["open_width_by_category"]:
            del d["open_width_by_category"]
        return d

    def trial_for(self, category: str) -> TrialConfig:
        """The label trial's settings for an object of ``category``."""
        width = self.open_width_by_category.get(category)
        return self.trial if width is None else replace(self.trial, open_width=float(width))


def object_seed(seed: int, name: str) -> int:
    """A per-object seed independent of processing order."""
    return int.from_bytes(hashlib.sha256(f"{seed}:{name}".encode()).digest()[:4], "little")


def generate_object_arrays(object_json: Path, config: GenerateConfig) -> tuple[dict[str, np.ndarray], dict]:
    """Run the whole per-object pipeline; returns the arrays to store and timing stats."""
    from gpnet_ros.core.grasp_frame import GraspPoses, backed_off, depth_steps
    from gpnet_ros.core.reserved_objects import check_dataset_source
    from gpnet_ros.core.rotations import rotation_to_quat_xyzw_batch
    from gpnet_ros.objects.model import read_object
    from gpnet_ros.sim.trial import choose_depths, run_trials
    from gpnet_ros.sim.views import render_views
    from gpnet_ros.sim.world import TrialWorld

    model = read_object(object_json)
    check_dataset_source(model.name)
    check_dataset_source(model.source)
    seed = object_seed(config.seed, model.name)
    rng = np.random.default_rng(seed)
    timing = {}
    t = time.perf_counter()
    with TrialWorld() as world:
        stable = world.settle(model, seed)
        timing["settle"] = time.perf_counter() - t

        t = time.perf_counter()
        cands, keep = _distinct_candidates(model, stable, config, rng)
        timing["sample"] = time.perf_counter() - t

        t = time.perf_counter()
        shifts = depth_steps(config.max_depth, config.depth_step)
        trial = config.trial_for(model.category)
        depths = choose_depths(world, stable, cands.poses.subset(keep), shifts, trial,
                               limit=config.grasps_per_object)
        feasible = np.isfinite(depths)
        keep, depths = keep[feasible][: config.grasps_per_object], depths[feasible][: config.grasps_per_object]
        poses = cands.poses.subset(keep)
        pair_idx = cands.pair_index[keep]
        pairs = cands.pairs
        timing["depths"] = time.perf_counter() - t

        t = time.perf_counter()
        scores = _pair_scores(pairs, pair_idx, stable.T_object_model[:3, 3], model.friction)
        timing["ferrari_canny"] = time.perf_counter() - t

        t = time.perf_counter()
        c1, c2 = pairs.c1[pair_idx], pairs.c2[pair_idx]
        at_depth = GraspPoses(backed_off(poses.centres, poses.rotations, depths), poses.rotations, poses.widths)
        trials = run_trials(world, stable, at_depth, trial, contacts=(c1, c2))
        timing["trials"] = time.perf_counter() - t

    t = time.perf_counter()
    views = render_views(model.mesh_path, stable.T_world_model, stable.T_world_object, config.views, rng,
                         depth_noise_std=config.depth_noise_std)
    timing["views"] = time.perf_counter() - t

    f4 = np.float32
    arrays = {
        "grasp_centres": poses.centres.astype(f4),
        "grasp_quats_xyzw": rotation_to_quat_xyzw_batch(poses.rotations).reshape(-1, 4).astype(f4),
        "grasp_widths": poses.widths.astype(f4),
        "grasp_contacts1": c1.astype(f4),
        "grasp_contacts2": c2.astype(f4),
        "grasp_pitch": cands.phi[keep].astype(f4),
        "grasp_depths": depths.astype(f4),
        "grasp_labels": trials.labels.astype(np.uint8),
        "grasp_scores": scores.astype(f4),
        "T_world_model": stable.T_world_model,
        "T_world_object": stable.T_world_object,
        **_view_arrays(views),
        "object_json": np.array(json.dumps(model.to_dict(), sort_keys=True)),
        "meta_json": np.array(json.dumps({"seed": seed, "settled": bool(stable.settled),
                                          "generator_version": GENERATOR_VERSION, "trial_reset": TRIAL_RESET},
                                         sort_keys=True)),
    }
    stats = {"name": model.name, "category": model.category, "trials": len(poses), "candidates": int(len(feasible)),
             "collision_free": int(feasible.sum()),
             "trials_per_s": trials.trials_per_s, "timing_s": timing}
    return arrays, stats


def _distinct_candidates(model: ObjectModel, stable: StablePose, config: GenerateConfig,
                         rng: np.random.Generator) -> tuple[GraspCandidates, np.ndarray]:
    """Steps 2-3: antipodal candidates on the settled mesh (object frame) and the indices
    ``keep`` (int array) of the distinct ones, near-duplicates removed."""
    mesh = trimesh.load(model.mesh_path, force="mesh", process=False)
    mesh.apply_transform(stable.T_object_model)
    num_pairs = math.ceil(config.oversample * config.grasps_per_object / config.pitch_per_pair)
    cands = sample_grasp_candidates(mesh, model.friction, num_pairs, config.pitch_per_pair, rng,
                                    min_height=config.min_contact_height,
                                    pitch_half_range=np.deg2rad(config.pitch_half_range_deg))
    keep = remove_near_duplicates(cands.poses.centres, cands.poses.rotations, config.dedupe_distance,
                                  np.deg2rad(config.dedupe_angle_deg))
    return cands, np.asarray(keep, dtype=int)


def _pair_scores(pairs: ContactPairs, pair_idx: np.ndarray, com: np.ndarray, friction: float) -> np.ndarray:
    """Step 5: the Ferrari-Canny score of each grasp's contact pair ``pairs[pair_idx]`` (G,),
    computed once per pair used (its pitch angles share it)."""
    used, inverse = np.unique(pair_idx, return_inverse=True)
    fc_pairs = ferrari_canny_batch(pairs.c1[used], pairs.c2[used], pairs.n1[used], pairs.n2[used], com, friction)
    return fc_pairs[inverse]


def _view_arrays(views: list) -> dict[str, np.ndarray]:
    """The record's view arrays: points of all views (V*, 3) with per-view ``offsets`` (V+1,),
    camera poses (V, 4, 4) and intrinsics (V, 6) ``width, height, fx, fy, cx, cy``."""
    offsets = np.cumsum([0] + [len(v.points) for v in views]).astype(np.int64)
    intr = np.array([[v.intrinsics.width, v.intrinsics.height, v.intrinsics.fx, v.intrinsics.fy,
                      v.intrinsics.cx, v.intrinsics.cy] for v in views], dtype=np.float64).reshape(-1, 6)
    points = np.concatenate([v.points for v in views]) if views else np.zeros((0, 3))
    return {"view_points": points.astype(np.float32),
            "view_offsets": offsets,
            "view_T_object_camera": np.array([v.T_object_camera for v in views]).reshape(-1, 4, 4),
            "view_intrinsics": intr}


def _object_task(object_json: str, out_file: str, config: GenerateConfig) -> dict:
    t0 = time.perf_counter()
    arrays, stats = generate_object_arrays(Path(object_json), config)
    write_record(Path(out_file), arrays)
    stats["seconds"] = time.perf_counter() - t0
    stats["pid"] = os.getpid()  # which process did it (a pool or Ray worker, or the main one)
    return stats


def _is_complete(path: Path, expected_sha256: str | None = None) -> bool:
    """Whether ``path`` holds a usable record: it reads in full (zip CRCs checked) and, when an
    earlier manifest listed it, still has that manifest's checksum."""
    if not path.is_file():
        return False
    try:
        read_record(path, expected_sha256)
        return True
    except DatasetError as exc:
        log.warning("%s; regenerating it", exc)
        return False


def _previous_checksums(out_dir: Path) -> dict[str, str]:
    """file -> sha256 from an earlier run's manifest (empty when there is none or it is unreadable)."""
    path = out_dir / "manifest.json"
    if not path.is_file():
        return {}
    try:
        return {e["file"]: e["sha256"] for e in json.loads(path.read_text())["objects"]}
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        log.warning("%s is unreadable (%s); it will be rewritten", path, exc)
        return {}


@contextlib.contextmanager
def _claimed_out_dir(out_dir: Path, config: GenerateConfig):
    """Hold ``<out>/.generate.lock`` for the run (the kernel drops it when the process dies, even
    by SIGKILL), remove temporary files that killed writes left, and refuse a folder that holds
    a dataset generated with other parameters (mixing them would give a wrong manifest)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".generate.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetError(f"another `gpnet data generate` is writing to {out_dir}") from None
        for stale in [*out_dir.glob(".*.tmp"), *(out_dir / "grasps").glob(".*.tmp")]:
            stale.unlink()
        record = out_dir / "generate_config.json"
        # how the trials start is part of what made the labels: a run begun with another
        # TRIAL_RESET (older records: none, i.e. 1) is not resumed
        wanted = json.loads(canonical_json({**config.to_dict(), "trial_reset": TRIAL_RESET}))
        previous = wanted
        try:
            if record.is_file():
                previous = json.loads(record.read_text())
            elif (out_dir / "manifest.json").is_file():  # datasets from before the record existed
                previous = json.loads((out_dir / "manifest.json").read_text())["generator"]["config"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise DatasetError(f"{out_dir}: cannot tell which parameters generated it ({exc}); "
                               f"give another --out") from exc
        if previous != wanted:
            changed = sorted(k for k in set(previous) | set(wanted) if previous.get(k) != wanted.get(k))
            raise DatasetError(f"{out_dir} holds a dataset generated with other parameters ({', '.join(changed)} "
                               f"differ); give another --out or the same parameters")
        atomic_write_text(record, canonical_json(wanted))
        yield


def list_object_files(objects_dir: Path) -> list[Path]:
    files = sorted(Path(objects_dir).glob("*.json"))
    if not files:
        raise FileNotFoundError(f"no object files (*.json) in {objects_dir}: run `gpnet data objects` first")
    return files


def generate_dataset(objects_dir: Path, out_dir: Path, config: GenerateConfig, workers: int = 2,
                     ray_address: str | None = None, progress: bool = True, limit: int | None = None) -> dict:
    """Generate (or resume) a dataset for every object in ``objects_dir``; returns the manifest.

    ``limit`` stops after that many newly generated objects (for tests of resumption) and
    then writes no manifest.
    """
    objects_dir, out_dir = Path(objects_dir), Path(out_dir)
    files = list_object_files(objects_dir)
    with _claimed_out_dir(out_dir, config):
        return _generate_claimed(files, objects_dir, out_dir, config, workers, ray_address, progress, limit)


def _generate_claimed(files: list[Path], objects_dir: Path, out_dir: Path, config: GenerateConfig, workers: int,
                      ray_address: str | None, progress: bool, limit: int | None) -> dict:
    grasp_dir = out_dir / "grasps"
    grasp_dir.mkdir(parents=True, exist_ok=True)
    previous = _previous_checksums(out_dir)
    todo = [f for f in files if not _is_complete(grasp_dir / f"{f.stem}.npz", previous.get(f"grasps/{f.stem}.npz"))]
    if limit is not None:
        todo = todo[:limit]
    log.info("%d objects, %d to generate, %s", len(files), len(todo),
             f"Ray cluster {ray_address}" if ray_address else f"{workers} workers")
    bar = Progress(total=len(files), initial=len(files) - len(todo), unit="obj", disable=not progress,
                   desc="generate")
    total_trials, t_start = 0, time.perf_counter()
    log_path = out_dir / "generation_log.jsonl"

    def done(stats: dict) -> None:
        nonlocal total_trials
        total_trials += stats["trials"]
        rate = total_trials / max(time.perf_counter() - t_start, 1e-9)
        bar.set_postfix_str(f"{rate:.0f} trials/s")
        bar.update(1)
        with open(log_path, "a") as fh:  # timings only: nothing reads it back
            fh.write(json.dumps(stats) + "\n")

    try:
        if ray_address and todo:
            _run_on_ray(ray_address, todo, grasp_dir, config, done)
        elif workers <= 1:
            for f in todo:
                done(_object_task(str(f), str(grasp_dir / f"{f.stem}.npz"), config))
        elif todo:
            with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
                futures = [pool.submit(_object_task, str(f), str(grasp_dir / f"{f.stem}.npz"), config)
                           for f in todo]
                for fut in as_completed(futures):
                    done(fut.result())
    finally:
        bar.close()
    if limit is not None and any(not (grasp_dir / f"{f.stem}.npz").is_file() for f in files):
        return {}
    return build_manifest(objects_dir, out_dir, config)


def _run_on_ray(address: str, todo: list[Path], grasp_dir: Path, config: GenerateConfig, done) -> None:
    """One Ray task per object (one CPU each). The workers read the object files and write the
    records themselves, so every node must see ``objects_dir`` and ``out`` at the same paths
    (a shared filesystem) and have gpnet_ros installed in the Python that runs Ray."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("--ray needs the 'ray' package (in requirements.txt: run `make setup`)") from exc
    host, _, port = address.rpartition(":")
    if host and port.isdigit():  # HOST:PORT: fail at once, ray.init would retry for minutes
        try:
            socket.create_connection((host, int(port)), timeout=10).close()
        except OSError as exc:
            raise RuntimeError(f"cannot connect to the Ray cluster at {address}: {exc}") from exc
    try:
        ray.init(address=address, log_to_driver=False)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise RuntimeError(f"cannot connect to the Ray cluster at {address}: {exc}") from exc
    try:
        task = ray.remote(num_cpus=1)(_object_task)
        pending = [task.remote(str(f), str(grasp_dir / f"{f.stem}.npz"), config) for f in todo]
        while pending:
            ready, pending = ray.wait(pending)
            for r in ready:
                done(ray.get(r))
    finally:
        ray.shutdown()


def label_shares(labels: np.ndarray) -> dict[str, float]:
    n = max(len(labels), 1)
    return {lab.name.lower(): float(np.sum(labels == lab)) / n for lab in TrialLabel}


def build_manifest(objects_dir: Path, out_dir: Path, config: GenerateConfig) -> dict:
    """Manifest from the per-object files: objects, categories, split, counts, label shares,
    generator version and parameters, checksums. Deterministic (no timestamps)."""
    files = list_object_files(objects_dir)
    entries, by_category, labels_by_category = [], {}, {}
    for f in files:
        path = out_dir / "grasps" / f"{f.stem}.npz"
        rec = read_record(path)
        info = rec.object_info
        labels = rec.arrays["grasp_labels"]
        by_category.setdefault(info["category"], []).append(info["name"])
        labels_by_category.setdefault(info["category"], []).append(labels)
        entries.append({"name": info["name"], "category": info["category"], "file": f"grasps/{path.name}",
                        "sha256": sha256_file(path), "object": os.path.relpath(f.resolve(), out_dir.resolve()),
                        "grasps": int(len(labels)), "views": rec.num_views,
                        "positives": int(np.sum(labels == TrialLabel.SUCCESS)),
                        "labels": {k: int(np.sum(labels == lab)) for k, lab in
                                   ((lab.name.lower(), lab) for lab in TrialLabel)}})
    split = split_objects(by_category, config.test_fraction, config.seed, config.val_fraction)
    for e in entries:
        e["split"] = split[e["name"]]
    all_labels = np.concatenate([e for v in labels_by_category.values() for e in v]) if entries else np.zeros(0)
    manifest = {
        "format_version": FORMAT_VERSION,
        "generator": {"name": "gpnet_ros.data.generate", "version": GENERATOR_VERSION, "trial_reset": TRIAL_RESET,
                      "gpnet_ros": __version__, "config": config.to_dict()},
        "objects": entries,
        "counts": {"objects": len(entries), "train": sum(e["split"] == "train" for e in entries),
                   "val": sum(e["split"] == "val" for e in entries),
                   "test": sum(e["split"] == "test" for e in entries),
                   "grasps": int(len(all_labels)), "views": int(sum(e["views"] for e in entries))},
        "label_shares": label_shares(all_labels),
        "label_shares_by_category": {c: label_shares(np.concatenate(v)) for c, v in sorted(labels_by_category.items())},
        "splits_by_category": {c: {k: sum(split[n] == k for n in names) for k in ("train", "val", "test")}
                               for c, names in sorted(by_category.items())},
    }
    return write_manifest(out_dir, manifest)
