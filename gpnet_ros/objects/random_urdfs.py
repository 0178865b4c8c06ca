"""pybullet_data's ``random_urdfs`` (1000 random blob objects) as dataset objects, and the
rule that keeps their evaluation part clean.

``random_urdfs`` 000-299 may be training objects, 300-399 are the validation objects for real
shapes, and 400-999 are reserved for independent evaluation of the shipped model: no dataset,
training run, script or test of the project loads them. :func:`check_dataset_source` is the
guard every dataset path calls (object import, generation, training data).
"""
from __future__ import annotations

import dataclasses
import logging
import re
from pathlib import Path

from .model import ObjectModel, write_object

log = logging.getLogger(__name__)

#: Category given to imported random_urdfs objects.
CATEGORY = "random_urdfs"
#: Indices usable for training, validation; everything from RESERVED_FROM up is reserved.
TRAIN_INDICES = range(0, 300)
VAL_INDICES = range(300, 400)
RESERVED_FROM = 400

_INDEX = re.compile(r"random_urdfs[/\\_](\d{3})")


class ReservedObjectError(ValueError):
    """An object reserved for independent evaluation was about to enter the project's data."""


def random_urdf_index(text: str) -> int | None:
    """The random_urdfs index named in a path or object name (``.../random_urdfs/123/123.urdf``,
    ``random_urdfs_123``), or None when it names none."""
    m = _INDEX.search(str(text))
    return int(m.group(1)) if m else None


def check_dataset_source(text: str) -> None:
    """Raise :class:`ReservedObjectError` when ``text`` (a path, an object name or source)
    names a reserved random_urdfs object (index 400 or more)."""
    idx = random_urdf_index(text)
    if idx is not None and idx >= RESERVED_FROM:
        raise ReservedObjectError(
            f"{text}: random_urdfs {idx:03d} is reserved for independent evaluation "
            f"(indices {RESERVED_FROM}-999 never enter a dataset); use 000-{RESERVED_FROM - 1:03d}")


def split_of_index(idx: int) -> str:
    """'train' (000-299) or 'val' (300-399); reserved indices raise."""
    check_dataset_source(f"random_urdfs_{idx:03d}")
    return "train" if idx in TRAIN_INDICES else "val"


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
        from tqdm import tqdm

        items = tqdm(items, desc="random_urdfs", unit="obj")
    models = []
    for i in items:
        try:
            model = load_urdf_object(urdf_path(i), out_dir, name=f"{CATEGORY}_{i:03d}")
        except ValueError as exc:  # e.g. random_urdfs/168: every vertex is NaN
            log.warning("random_urdfs %03d skipped: %s", i, exc)
            continue
        model = dataclasses.replace(model, category=CATEGORY)
        write_object(model, out_dir)
        models.append(model)
    return models
