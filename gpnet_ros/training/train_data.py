"""What a GPNet training run trains and validates on, and each step's batch of clouds.

:func:`load_training_data` reads the train splits of the roots given, either generated datasets
(stored views) or committed label sets (gpnet_ros.data.labels: objects rebuilt from their
meshes, views rendered online or, with ``stored_views``, once and cached), and picks the
validation objects from every root's val split in turn (rank 0 alone validates; the test
splits are never read). :func:`draw_batch` gives the clouds of one step of the global batch:
cloud ``i`` of step ``s`` is a function of (seed, s, i) only, so a resumed run and any number
of DDP processes see the same clouds.
"""
from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpnet_ros.data.labels import is_label_set, label_set_folder
from gpnet_ros.model.gpnet import GPNetConfig
from gpnet_ros.model.training_data import CloudSample, ObjectData, load_label_split, load_split, make_sample
from gpnet_ros.training.train_config import TrainConfig, TrainingError

# the training run's log lines keep the logger name they have always had
log = logging.getLogger("gpnet_ros.training.train")

SAMPLE_STREAM = 2  # version of draw_batch's draw: a checkpoint of another version does not resume bit-identically


@dataclass
class TrainingData:
    """The train splits of ``roots`` and the validation objects (rank 0; ``[]`` on the others)."""

    roots: list[Path]
    online: bool                 # label sets: training clouds rendered from the meshes
    objects: list[ObjectData]    # training objects of every root, pooled
    manifests: list[dict]        # one per root
    val_objects: list

    def info(self) -> dict:
        """The checkpoints' ``dataset`` entry: paths, manifest ids, counts, validation objects."""
        return {"path": ",".join(str(r.resolve()) for r in self.roots),
                "manifest_id": "+".join(m["manifest_id"] for m in self.manifests),
                "train_objects": len(self.objects),
                "val_objects": [o.name for o in self.val_objects],
                "shards": [{"path": str(r.resolve()), "manifest_id": m["manifest_id"],
                            "counts": m.get("counts", {})} for r, m in zip(self.roots, self.manifests, strict=True)]}


def load_training_data(data: Path | Sequence[Path], objects_dir: Path | None, config: TrainConfig,
                       rank: int) -> TrainingData:
    """Training and validation objects of ``data``: dataset folders or label sets, not both
    (TrainingError); label-set objects are rebuilt into ``objects_dir/<set>`` (default data/objects)."""
    roots = [Path(data)] if isinstance(data, (str, Path)) else [Path(d) for d in data]
    online = all(is_label_set(r) for r in roots)
    if not online and any(is_label_set(r) for r in roots):
        raise TrainingError("give either label sets (labels/...) or generated datasets, not both")
    if online:
        return _label_sets(roots, Path(objects_dir or Path("data") / "objects"), config, rank)
    objects, manifests = [], []
    for root in roots:
        objs, manifest = load_split(root, "train")
        objs = training_share(objs, config.train_fraction)
        objects += objs
        manifests.append(manifest)
    val_objects = validation_objects(roots, config.val_objects, config.val_views) if rank == 0 else []
    return TrainingData(roots, False, objects, manifests, val_objects)


def _label_sets(roots: list[Path], base: Path, config: TrainConfig, rank: int) -> TrainingData:
    """:func:`load_training_data` of label sets: each set's validation share in turn."""
    objects, manifests, val_objects = [], [], []
    for i, root in enumerate(roots):
        objects_dir = base / label_set_folder(root).name   # one folder per set, whichever shards are used
        objs, manifest = load_label_split(root, objects_dir, "train")
        objs = training_share(objs, config.train_fraction)
        if config.stored_views:
            for obj in objs:
                obj.views = fixed_views(obj, objects_dir, config.stored_views)
        objects += objs
        manifests.append(manifest)
        share = config.val_objects // len(roots) + (i < config.val_objects % len(roots))
        if rank == 0 and share:
            val_objects += label_validation_objects(root, objects_dir, share, config.val_views)
    return TrainingData(roots, True, objects, manifests, val_objects)


def training_share(objects: list[ObjectData], fraction: float) -> list[ObjectData]:
    """The first ``ceil(fraction * len(objects))`` of ``objects`` ordered by the SHA-256 of their
    names, in their own order: a share of a set that depends on the names only, nested (a
    smaller share is inside a larger one) and spread over the set's shards and categories."""
    if fraction >= 1.0:
        return list(objects)
    keep = math.ceil(fraction * len(objects))
    ranked = sorted(range(len(objects)), key=lambda i: hashlib.sha256(objects[i].name.encode()).hexdigest())
    chosen = set(ranked[:keep])
    return [o for i, o in enumerate(objects) if i in chosen]


def draw_batch(objects: list[ObjectData], step: int, indices: range, config: TrainConfig,
               model_config: GPNetConfig) -> list[CloudSample]:
    """Clouds ``indices`` of the global batch of step ``step``: cloud ``i`` is a function of
    (seed, step, i) only, whichever process draws it."""
    out = []
    for i in indices:
        rng = np.random.default_rng([config.seed, step, i])
        for _ in range(1000):  # a view with too few points or no proposal gives None: draw again
            obj = objects[rng.integers(len(objects))]
            s = make_sample(obj, int(rng.integers(len(obj.views))), model_config.num_points, config.num_contacts,
                            model_config.proposals, rng, config.augment, config.num_ap, config.num_reg)
            if s is not None:
                out.append(s)
                break
        else:
            raise TrainingError("1000 draws gave no usable training cloud: are the training views empty?")
    return out


def label_validation_objects(labels: Path, objects: Path, count: int, views: int) -> list:
    """Up to ``count`` objects of a label set's val split, spread evenly over each shard's val
    objects (shards in turn), with views fixed by seed (eval.harness.label_objects)."""
    from gpnet_ros.eval.harness import label_objects

    try:
        pool = label_objects(labels, objects, "val", views=views)
    except ValueError as exc:
        raise TrainingError(f"no validation objects in {labels}: {exc}") from exc
    by_shard: dict[str, list] = {}
    for o in pool:
        by_shard.setdefault(o.source, []).append(o)
    return _spread(list(by_shard.values()), count)


def fixed_views(obj, objects: Path, views: int) -> list[np.ndarray]:
    """``views`` views of a label-set object (object frame), fixed by its name, without noise
    (as the stored datasets rendered them), rendered once and cached in ``objects/views_train/``."""
    from gpnet_ros.sim.views import cached_views

    src = obj.render
    return cached_views(Path(objects) / "views_train" / f"{obj.name}_{views}.npz", obj.name, 1, src.mesh_path,
                        src.T_world_model, src.T_world_object, views)[0]


def _spread(pools: list[list], count: int) -> list:
    """Up to ``count`` items from the pools in turn, each pool's share spread evenly over it."""
    per = [count // len(pools) + (i < count % len(pools)) for i in range(len(pools))]
    out = []
    for pool, k in zip(pools, per, strict=True):
        idx = np.unique(np.linspace(0, len(pool) - 1, min(k, len(pool))).round().astype(int))
        out += [pool[i] for i in idx]
    return out


def validation_objects(roots: Sequence[Path], count: int, views: int) -> list:
    """Up to ``count`` objects of the datasets' val splits (first ``views`` views each), taken
    from the shards in turn and spread evenly over each shard's val objects, so that every
    source is in the validation metric. Raises TrainingError when no shard has a val split."""
    from gpnet_ros.eval.harness import dataset_objects

    pools = []
    for root in roots:
        try:
            pools.append(dataset_objects(root, "val", views=views))
        except ValueError:
            log.warning("%s has no val split: it gives no validation objects", root)
    if not pools:
        raise TrainingError(f"no validation objects: none of {[str(r) for r in roots]} has a val split "
                            f"(model selection never uses the test split; regenerate with --val-fraction > 0)")
    return _spread(pools, count)
