"""Scaled copies of objects, and the size rule of cluttered scenes.

In a pile an object comes to rest in any of its stable poses, not standing on its base as
the single-object scenes put it. A box of sides a <= b <= c resting on any face shows b or
c across the table, so a parallel-jaw gripper can grasp it from the side or from above in
every rest pose only when its middle side b fits between the fingers with room to spare.
Clutter-removal benchmarks choose their objects to fit the gripper (VGN, GIGA); here the
procedural objects are shrunk, when needed, until their middle side is at most
:data:`CLUTTER_MIDDLE_SIDE` (75 mm for the 85 mm stroke of the 2F-85).

Scaling is uniform about the model frame's origin (the centre of mass), so the model frame
stays the centre-of-mass frame; the mass scales with the volume (same density), but stays at
least the procedural generator's lightest, 50 g (lighter ones slipped out of held grasps).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

from gpnet_ros.objects.meshio import export_obj, extents_of
from gpnet_ros.objects.model import ObjectModel, write_object
from gpnet_ros.objects.procedural import MASS_RANGE

#: Largest middle bounding-box side of an object in a cluttered scene, metres.
CLUTTER_MIDDLE_SIDE = 0.075


def scaled_copy(model: ObjectModel, scale: float, out_dir: Path) -> ObjectModel:
    """``model`` scaled by ``scale`` (> 0) about its model-frame origin, written to ``out_dir``
    as ``<name>_x<scale>`` (mesh, collision parts, JSON); mass times ``scale ** 3``, but not
    below the procedural generator's lightest mass (MASS_RANGE[0], 50 g) unless the model
    already was: PyBullet's contacts throw an object far lighter than the fingers out of a grasp
    that holds it at that mass (docs/DESIGN_NOTES.md, Clutter failures after that)."""
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale}")
    out_dir = Path(out_dir)
    name = f"{model.name}_x{scale:.3f}"

    def scaled(path: Path, target: Path) -> tuple[Path, trimesh.Trimesh]:
        mesh = trimesh.load(str(path), force="mesh", process=False)
        mesh.apply_scale(scale)
        return export_obj(mesh, target), mesh

    mesh_path, mesh = scaled(model.mesh_path, out_dir / f"{name}.obj")
    parts = tuple(scaled(pth, out_dir / "collision" / name / f"part_{i:03d}.obj")[0]
                  for i, pth in enumerate(model.collision_paths))
    copy = replace(model, name=name, mesh_path=mesh_path, collision_paths=parts,
                   mass=max(float(model.mass) * scale ** 3, min(float(model.mass), MASS_RANGE[0])),
                   extents=extents_of(mesh))
    write_object(copy, out_dir)
    return copy


def middle_side(model: ObjectModel) -> float:
    """The middle of the three bounding-box sides, metres."""
    return float(np.sort(np.asarray(model.extents, dtype=float))[1])


def fit_for_clutter(model: ObjectModel, out_dir: Path, middle: float = CLUTTER_MIDDLE_SIDE) -> ObjectModel:
    """``model`` itself when its middle side is at most ``middle``, else a copy scaled down to
    it (see the module docstring)."""
    m = middle_side(model)
    return model if m <= middle else scaled_copy(model, middle / m, out_dir)
