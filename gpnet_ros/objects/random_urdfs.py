"""pybullet_data's ``random_urdfs`` (1000 random blob objects) as dataset objects, and the
rule that keeps their evaluation part clean.

``random_urdfs`` 000-299 may be training objects, 300-399 are the validation objects for real
shapes, and 400-999 are reserved for independent evaluation of the shipped model: no dataset,
training run, script or test of the project loads them. :func:`check_dataset_source` is the
guard every dataset path calls (object import, generation, training data); the rule itself
lives in :mod:`gpnet_ros.core.reserved_objects`.
"""
from __future__ import annotations

import logging
from pathlib import Path

from gpnet_ros.core.progress import Progress
from gpnet_ros.core.reserved_objects import (
    CATEGORY,
    RESERVED_FROM,
    ReservedObjectError,
    check_dataset_source,
    random_urdf_index,
    split_of_index,
)

from .model import ObjectModel

log = logging.getLogger(__name__)

__all__ = ["CATEGORY", "RESERVED_FROM", "ReservedObjectError", "check_dataset_source", "import_random_urdfs",
           "parse_range", "random_urdf_index", "split_of_index", "urdf_path"]


def parse_range(text: str) -> range:
    """``"0-399"`` -> range(0, 400); ``"7"`` -> range(7, 8). Reserved indices raise."""
    lo, _, hi = text.partition("-")
    try:
        r = range(int(lo), int(hi or lo) + 1)
    except ValueError:
        raise ValueError(f"expected a random_urdfs range like 0-399, got {text!r}") from None
    if len(r) == 0 or r.start < 0:
        raise ValueError(f"empty or negative random_urdfs range {text!r}")
    check_dataset_source(f"random_urdfs_{r.stop - 1:03d}")
    return r


def urdf_path(idx: int) -> Path:
    import pybullet_data

    check_dataset_source(f"random_urdfs_{idx:03d}")
    return Path(pybullet_data.getDataPath()) / "random_urdfs" / f"{idx:03d}" / f"{idx:03d}.urdf"


def import_random_urdfs(indices: range, out_dir: Path, progress: bool = False) -> list[ObjectModel]:
    """Load random_urdfs ``indices`` at the scale their URDFs give (as ``gpnet eval --object``
    loads them) into ``out_dir`` as objects named ``random_urdfs_NNN`` of category
    :data:`CATEGORY`. Reserved indices raise before anything is loaded; a file that does not
    load (pybullet_data's 168 has only NaN vertices) is skipped with a warning."""
    from .loaders import load_urdf_object

    for i in (indices.start, indices.stop - 1):
        check_dataset_source(f"random_urdfs_{i:03d}")
    out_dir = Path(out_dir)
    items = list(indices)
    if progress:
        items = Progress(items, desc="random_urdfs", unit="obj")
    models = []
    for i in items:
        try:
            models.append(load_urdf_object(urdf_path(i), out_dir, name=f"{CATEGORY}_{i:03d}", category=CATEGORY))
        except ReservedObjectError:
            raise
        except ValueError as exc:  # e.g. random_urdfs/168: every vertex is NaN
            log.warning("random_urdfs %03d skipped: %s", i, exc)
    return models
