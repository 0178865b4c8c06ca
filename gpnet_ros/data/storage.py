"""On-disk format of the grasp dataset: one ``.npz`` per object plus ``manifest.json``.

Per-object file ``<root>/grasps/<name>.npz`` (all poses in the OBJECT frame of docs/ARCHITECTURE.md:
origin on the table under the object's centre of mass, z up; metres; quaternions x, y, z, w):

  grasp_centres (K,3) f4, grasp_quats_xyzw (K,4) f4, grasp_widths (K,) f4,
  grasp_contacts1 (K,3) f4, grasp_contacts2 (K,3) f4, grasp_pitch (K,) f4,
  grasp_labels (K,) u1 (gpnet_ros.sim.trial.TrialLabel), grasp_scores (K,) f4 (Ferrari-Canny, -1 = no
  force closure), grasp_depths (K,) f4 (generator version 2 on: how far the trial backed the
  gripper away from the contacts' midpoint along its approach, m), T_world_model (4,4) f8, T_world_object (4,4) f8,
  view_points (P,3) f4 (all views concatenated), view_offsets (V+1,) i8 (view v is
  view_points[off[v]:off[v+1]]), view_T_object_camera (V,4,4) f8, view_intrinsics (V,6) f8
  (width, height, fx, fy, cx, cy), object_json (str: the ObjectModel), meta_json (str).

Writes are atomic (temporary file + ``os.replace``), so a file that exists is complete; the
manifest records each file's sha256 so later corruption is detected and named.
"""
from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpnet_ros.core.atomic_io import atomic_write_bytes

FORMAT_VERSION = 1
GRASP_KEYS = ("grasp_centres", "grasp_quats_xyzw", "grasp_widths", "grasp_contacts1", "grasp_contacts2",
              "grasp_pitch", "grasp_labels", "grasp_scores")
VIEW_KEYS = ("view_points", "view_offsets", "view_T_object_camera", "view_intrinsics")
REQUIRED_KEYS = GRASP_KEYS + VIEW_KEYS + ("T_world_model", "T_world_object", "object_json", "meta_json")


class DatasetError(RuntimeError):
    """A dataset file is missing, corrupt or of another format version (the message names it)."""


@dataclass(frozen=True, eq=False)
class ObjectRecord:
    """Everything stored for one object; arrays as documented in the module docstring."""

    arrays: dict[str, np.ndarray]

    @property
    def object_info(self) -> dict:
        return json.loads(str(self.arrays["object_json"]))

    @property
    def meta(self) -> dict:
        return json.loads(str(self.arrays["meta_json"]))

    @property
    def num_grasps(self) -> int:
        return len(self.arrays["grasp_labels"])

    @property
    def num_views(self) -> int:
        return len(self.arrays["view_offsets"]) - 1

    def view(self, v: int) -> np.ndarray:
        """Points (N, 3) of view ``v`` in the object frame."""
        off = self.arrays["view_offsets"]
        if not 0 <= v < self.num_views:
            raise IndexError(f"view {v} out of range (0..{self.num_views - 1})")
        return self.arrays["view_points"][off[v]:off[v + 1]]


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_record(path: Path, arrays: dict[str, np.ndarray]) -> str:
    """Atomically write one object's ``.npz`` (compressed); returns its sha256."""
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"record for {path.name} lacks {missing}")
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    data = buf.getvalue()
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def read_record(path: Path, expected_sha256: str | None = None) -> ObjectRecord:
    """Load one object's record; DatasetError naming the file if it is missing, corrupt,
    fails its checksum or lacks keys."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"dataset file {path} is missing")
    if expected_sha256 is not None and sha256_file(path) != expected_sha256:
        raise DatasetError(f"dataset file {path} is corrupt: sha256 differs from the manifest")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile.BadZipFile, ValueError, EOFError, ...
        raise DatasetError(f"dataset file {path} cannot be read ({exc.__class__.__name__}: {exc})") from exc
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise DatasetError(f"dataset file {path} lacks {missing}")
    return ObjectRecord(arrays)


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, indent=1)


def manifest_id(manifest: dict) -> str:
    """Content id of a manifest: sha256 (first 16 hex) of everything but the id itself."""
    body = {k: v for k, v in manifest.items() if k != "manifest_id"}
    return hashlib.sha256(canonical_json(body).encode()).hexdigest()[:16]


def write_manifest(root: Path, manifest: dict) -> dict:
    """Write ``<root>/manifest.json`` atomically; returns the manifest with its ``manifest_id``."""
    manifest = dict(manifest)
    manifest["manifest_id"] = manifest_id(manifest)
    atomic_write_bytes(Path(root) / "manifest.json", canonical_json(manifest).encode())
    return manifest


def read_manifest(root: Path) -> dict:
    path = Path(root) / "manifest.json"
    if not path.is_file():
        raise DatasetError(f"{path} is missing: is {root} a gpnet dataset (gpnet data generate)?")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path} is corrupt: {exc}") from exc
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{path} has format version {manifest.get('format_version')}, "
                           f"this gpnet_ros reads {FORMAT_VERSION}")
    return manifest


def verify_dataset(root: Path) -> list[str]:
    """Checksums of every object file against the manifest; returns the problems (empty: OK)."""
    manifest = read_manifest(root)
    problems = []
    for entry in manifest["objects"]:
        path = Path(root) / entry["file"]
        if not path.is_file():
            problems.append(f"{path}: missing")
        elif sha256_file(path) != entry["sha256"]:
            problems.append(f"{path}: sha256 differs from the manifest (corrupt or modified)")
    return problems


def split_objects(names_by_category: dict[str, list[str]], test_fraction: float, seed: int,
                  val_fraction: float = 0.0) -> dict[str, str]:
    """Seeded split by object, stratified by category: name -> 'train' | 'val' | 'test'.

    pybullet_data's random_urdfs go by index (000-299 train, 300-399 val; the reserved
    400-999 raise). In every other category with at least 2 objects, at least one is test,
    and with ``val_fraction > 0`` and at least 3 objects, at least one is val."""
    from gpnet_ros.core.reserved_objects import CATEGORY, random_urdf_index, split_of_index

    rng = np.random.default_rng(seed)
    split = {}
    for category in sorted(names_by_category):
        names = sorted(names_by_category[category])
        if category == CATEGORY:
            split.update({n: split_of_index(random_urdf_index(n)) for n in names})
            continue
        order = rng.permutation(len(names))
        n_test = int(round(test_fraction * len(names)))
        n_val = int(round(val_fraction * len(names)))
        if len(names) >= 2:
            n_test = min(max(n_test, 1), len(names) - 1)
        if val_fraction > 0 and len(names) >= 3:
            n_val = min(max(n_val, 1), len(names) - n_test - 1)
        for rank, i in enumerate(order):
            split[names[i]] = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
    return split
