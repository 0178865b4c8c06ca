"""The object description shared by the generator, the simulator and the dataset code.

Frames and units
----------------
* MODEL FRAME: metres; origin at the centre of mass of the watertight mesh (uniform
  density); axes as the mesh file's axes. ``mesh_path`` and every file in
  ``collision_paths`` are expressed in this frame.
* WORLD: table plane z = 0, z up; a resting object has the pose ``T_world_model`` (4x4).
* OBJECT FRAME (what the network sees): origin on the table (z = 0) directly under the
  centre of mass, axes parallel to world.

Mass in kilograms; ``friction`` is the static (Coulomb) coefficient gamma, also used as
the half-angle ``atan(gamma)`` of the antipodal friction cone.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gpnet_ros.core.atomic_io import atomic_write_text

#: The paper's eight object categories (GPNet, section 5.1).
CATEGORIES: tuple[str, ...] = (
    "bowl",
    "bottle",
    "mug",
    "cylinder",
    "cuboid",
    "tissue_box",
    "soda_can",
    "toy_car",
)

#: Category of objects loaded from user files.
USER_CATEGORY = "user"


@dataclass(frozen=True)
class ObjectModel:
    """One graspable rigid object.

    Attributes:
        name: unique, filesystem-safe name, e.g. ``"mug_0003"``.
        category: one of :data:`CATEGORIES`, or ``"user"``.
        mesh_path: watertight triangle mesh (.obj) in the MODEL FRAME (metres, origin at
            the mesh's centre of mass).
        collision_paths: convex parts (.obj each) in the model frame, for PyBullet.
        mass: kilograms.
        friction: static friction coefficient gamma.
        extents: axis-aligned bounding-box side lengths (x, y, z) of the mesh in the
            model frame, metres.
        seed: generator seed (-1 for user objects).
        source: ``"procedural"`` or the original file path.
    """

    name: str
    category: str
    mesh_path: Path
    collision_paths: tuple[Path, ...]
    mass: float
    friction: float
    extents: tuple[float, float, float]
    seed: int
    source: str

    def to_dict(self, root: Path | None = None) -> dict[str, Any]:
        """JSON-friendly dict; paths are written relative to ``root`` when given.

        A path outside ``root`` is kept absolute.
        """

        def rel(p: Path) -> str:
            if root is None:
                return str(p)
            if _is_under(p, root):
                return Path(p).resolve().relative_to(Path(root).resolve()).as_posix()
            return str(Path(p).resolve())

        return {
            "name": self.name,
            "category": self.category,
            "mesh_path": rel(self.mesh_path),
            "collision_paths": [rel(p) for p in self.collision_paths],
            "mass": float(self.mass),
            "friction": float(self.friction),
            "extents": [float(e) for e in self.extents],
            "seed": int(self.seed),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], root: Path | None = None) -> ObjectModel:
        """Inverse of :meth:`to_dict`; relative paths are resolved against ``root``."""

        def absolute(s: str) -> Path:
            p = Path(s)
            if root is not None and not p.is_absolute():
                p = Path(root) / p
            return p

        try:
            extents = tuple(float(e) for e in d["extents"])
            if len(extents) != 3:
                raise ValueError(f"extents must have 3 values, got {d['extents']!r}")
            return cls(
                name=str(d["name"]),
                category=str(d["category"]),
                mesh_path=absolute(d["mesh_path"]),
                collision_paths=tuple(absolute(s) for s in d["collision_paths"]),
                mass=float(d["mass"]),
                friction=float(d["friction"]),
                extents=extents,  # type: ignore[arg-type]
                seed=int(d["seed"]),
                source=str(d["source"]),
            )
        except KeyError as exc:
            raise ValueError(f"object description lacks the key {exc.args[0]!r}") from exc


def _is_under(path: Path, root: Path) -> bool:
    try:
        Path(path).resolve().relative_to(Path(root).resolve())
        return True
    except ValueError:
        return False


def write_object(model: ObjectModel, out_dir: Path) -> Path:
    """Write ``<out_dir>/<name>.json`` atomically (temporary file, then ``os.replace``).

    Paths inside ``out_dir`` are stored relative to it, so the folder can be moved.
    Returns the JSON path.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{model.name}.json"
    text = json.dumps(model.to_dict(root=out_dir), indent=2, sort_keys=True) + "\n"
    atomic_write_text(target, text)
    return target


def read_object(json_path: Path) -> ObjectModel:
    """Read an object description written by :func:`write_object`."""
    json_path = Path(json_path)
    if not json_path.is_file():
        raise FileNotFoundError(f"object description not found: {json_path}")
    try:
        data = json.loads(json_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{json_path} is not valid JSON: {exc}") from exc
    try:
        return ObjectModel.from_dict(data, root=json_path.parent)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{json_path}: {exc}") from exc
