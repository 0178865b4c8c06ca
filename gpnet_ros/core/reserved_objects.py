"""Which of pybullet_data's ``random_urdfs`` the project may use: 000-299 for training,
300-399 for validation, 400-999 reserved for independent evaluation of the shipped model (no
dataset, training run, script or test of the project loads them).

Pure Python (no simulator, no mesh library): the training-data loader checks it too.
"""
from __future__ import annotations

import re

#: Category of imported random_urdfs objects (their split goes by index).
CATEGORY = "random_urdfs"
#: Indices usable for training, validation; everything from RESERVED_FROM up is reserved.
TRAIN_INDICES = range(0, 300)
VAL_INDICES = range(300, 400)
RESERVED_FROM = 400

_INDEX = re.compile(r"random_urdfs[/\\_](\d+)")


class ReservedObjectError(ValueError):
    """An object reserved for independent evaluation was about to enter the project's data."""


def random_urdf_index(text: str) -> int | None:
    """The random_urdfs index named in a path or object name (``.../random_urdfs/123/123.urdf``,
    ``random_urdfs_123``), or None when it names none."""
    m = _INDEX.search(str(text))
    return int(m.group(1)) if m else None


def check_dataset_source(text: str) -> None:
    """Raise :class:`ReservedObjectError` when ``text`` (a path, an object name or source)
    names a reserved random_urdfs object (index 400 or more), or a pybullet_data model other
    than random_urdfs (the mug, duck, teddy, ... are evaluation-only)."""
    idx = random_urdf_index(text)
    if idx is not None and idx >= RESERVED_FROM:
        raise ReservedObjectError(
            f"{text}: random_urdfs {idx:03d} is reserved for independent evaluation "
            f"(indices {RESERVED_FROM}-999 never enter a dataset); use 000-{RESERVED_FROM - 1:03d}")
    if idx is None and "pybullet_data" in str(text).replace("\\", "/").split("/"):
        raise ReservedObjectError(
            f"{text}: pybullet_data's models other than random_urdfs 000-{RESERVED_FROM - 1:03d} are "
            f"evaluation-only and never enter a dataset")


def split_of_index(idx: int) -> str:
    """'train' (000-299) or 'val' (300-399); reserved indices raise."""
    check_dataset_source(f"random_urdfs_{idx:03d}")
    return "train" if idx in TRAIN_INDICES else "val"
