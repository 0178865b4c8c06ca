"""Procedural objects of the paper's eight categories (GPNet, section 5.1).

Each category has a parameter sampler that builds a *nominal* watertight mesh (metres,
roughly real-world size, z up, the object standing on its base). The mesh is then
normalised as in the paper: scaled uniformly (aspect kept) so that the longest
bounding-box side is below 0.150 m and the shortest above 0.060 m, the scale drawn
uniformly from the allowed interval, and moved so that its centre of mass (uniform
density) is the origin: the MODEL FRAME of :class:`~gpnet_ros.objects.model.ObjectModel`.

Randomness comes only from ``np.random.default_rng([crc32(category), seed])``, so a seed
reproduces an object exactly and two categories with the same seed differ.

Files written by :func:`generate_object` into ``out_dir``::

    <name>.obj                    watertight mesh, model frame, metres
    <name>.json                   the ObjectModel (paths relative to out_dir)
    collision/<key>/part_NNN.obj  convex parts, same frame

Collision parts: the builders of the concave categories (bowl, bottle, mug, toy car)
know their shape's convex pieces (revolved profile pieces, torus segments, boxes and
wheels) and return them: exact, and far quicker and tighter than CoACD on thin walls.
The other categories go through :func:`~gpnet_ros.objects.decomposition.convex_parts`
(nearly convex: one hull; the soda can's recessed lid is filled by it).
"""

from __future__ import annotations

import hashlib
import zlib
from collections.abc import Callable, Iterable
from itertools import pairwise
from pathlib import Path

import numpy as np
import trimesh

from gpnet_ros.core.progress import Progress

from .decomposition import convex_parts, store_parts
from .families import FAMILIES, FAMILY_BUILDERS, family_scale
from .meshio import export_obj, extents_of, is_solid, union
from .model import CATEGORIES, ObjectModel, write_object

#: Paper's size rule: longest bounding-box side below this (m).
MAX_SIDE = 0.150
#: Paper's size rule: shortest bounding-box side above this (m).
MIN_SIDE = 0.060
#: Relative margin kept inside the size rule so that rounding never breaks it.
SIZE_MARGIN = 0.005
#: Samplers keep longest/shortest at most this, so the size rule can always hold.
MAX_ASPECT = 2.4
#: Scales are drawn from [lo, lo * SMALL_END_SPAN] within the size rule's [lo, hi]
#: (the shortest side then lies in 60..~78 mm).
SMALL_END_SPAN = 1.3
#: Density range of the solid material, kg/m^3.
DENSITY_RANGE = (150.0, 600.0)
#: Mass is clamped into this range (kg) so that the gripper can lift every object.
MASS_RANGE = (0.05, 0.6)
#: Static friction coefficient range.
FRICTION_RANGE = (0.4, 0.8)
#: Angular resolution of revolved and cylindrical shapes.
SECTIONS = 48

#: Sectors around the axis of the exact convex parts of revolved thin walls.
PART_SECTORS = 16

Rng = np.random.Generator
#: A builder's result: the watertight mesh, and its exact convex parts when the builder
#: knows them (None: :func:`~gpnet_ros.objects.decomposition.convex_parts` decides).
Shape = tuple[trimesh.Trimesh, list[trimesh.Trimesh] | None]


def category_rng(category: str, seed: int) -> Rng:
    """The generator used for ``(category, seed)``; categories with equal seeds differ."""
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return np.random.default_rng([zlib.crc32(category.encode("utf-8")), int(seed)])


# ----------------------------------------------------------------------------- helpers


def _revolve(profile: list[tuple[float, float]] | np.ndarray) -> trimesh.Trimesh:
    """Revolve a closed (r, z) profile about the z axis into a watertight solid.

    ``profile`` runs counter-clockwise in the (r, z) half-plane (r >= 0) and starts and
    ends on the axis (r = 0); the closing point is added here.
    """
    pts = np.asarray(profile, dtype=float)
    if not np.allclose(pts[0], pts[-1]):
        pts = np.vstack([pts, pts[:1]])
    r, z = pts[:, 0], pts[:, 1]
    signed_area = 0.5 * np.sum(r[:-1] * z[1:] - r[1:] * z[:-1])
    if signed_area <= 0:
        raise ValueError("revolve profile must be counter-clockwise")
    mesh = trimesh.creation.revolve(pts, sections=SECTIONS)
    mesh.merge_vertices()
    return mesh


def _revolved_parts(piece: np.ndarray, sectors: int) -> list[trimesh.Trimesh]:
    """Convex hulls of a convex (r, z) polygon revolved about z, one per angular sector.

    The sector boundaries fall on the angles that :func:`_revolve` samples, so the hulls'
    outer faces coincide with the mesh's; ``sectors=1`` gives one hull of the full
    revolution (for a piece that touches the axis).
    """
    if SECTIONS % sectors:
        raise ValueError(f"sectors={sectors} must divide SECTIONS={SECTIONS}")
    piece = np.asarray(piece, dtype=float)
    step = SECTIONS // sectors
    angles = 2 * np.pi * np.arange(SECTIONS + 1) / SECTIONS
    parts = []
    for j in range(sectors):
        a = angles[j * step : (j + 1) * step + 1]
        pts = np.stack(
            [np.outer(np.cos(a), piece[:, 0]), np.outer(np.sin(a), piece[:, 0]),
             np.broadcast_to(piece[:, 1], (len(a), len(piece)))],
            axis=-1,
        ).reshape(-1, 3)
        parts.append(trimesh.convex.convex_hull(pts))
    return parts


def _cylinder(radius: float, height: float, sections: int = SECTIONS) -> trimesh.Trimesh:
    """Closed cylinder about z, centred at the origin."""
    return trimesh.creation.cylinder(radius=radius, height=height, sections=sections)


def _translated(mesh: trimesh.Trimesh, xyz: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh = mesh.copy()
    mesh.apply_translation(xyz)
    return mesh


def _log_uniform(rng: Rng, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


# ----------------------------------------------------------------------------- shapes
# Every builder returns a nominal watertight mesh in metres, standing on z = 0 or centred.


def _bowl(rng: Rng) -> Shape:
    """Open thin-walled bowl: an elliptic shell on a short foot ring (concave).

    Exact convex parts: the foot disc, plus the wall cut into 4 strips along the profile
    and :data:`PART_SECTORS` sectors around the axis.
    """
    radius = rng.uniform(0.055, 0.075)  # outer rim radius
    height = radius * rng.uniform(0.86, 1.1)
    wall = rng.uniform(0.003, 0.006)
    bottom = wall * rng.uniform(1.0, 1.5)
    foot = radius * rng.uniform(0.3, 0.5)
    # outer surface: ellipse centred (0, height), semi-axes (radius, height), foot to rim
    phi = np.linspace(np.arcsin(foot / radius), np.pi / 2, 25)
    outer = np.c_[radius * np.sin(phi), height - height * np.cos(phi)]
    # inner surface: concentric smaller ellipse, axis to rim
    phi = np.linspace(0.0, np.pi / 2, 25)
    inner = np.c_[(radius - wall) * np.sin(phi), height - (height - bottom) * np.cos(phi)]
    mesh = _revolve(np.vstack([[0.0, 0.0], [foot, 0.0], outer, inner[::-1]]))
    base = np.vstack([[0.0, 0.0], [foot, 0.0], outer[0], inner[0]])
    parts = _revolved_parts(base, sectors=1)
    for a in range(0, 24, 6):
        strip = np.vstack([outer[a : a + 7], inner[a : a + 7][::-1]])
        parts += _revolved_parts(strip, sectors=PART_SECTORS)
    return mesh, parts


def _bottle(rng: Rng) -> Shape:
    """Closed bottle: body, smooth shoulder, neck and cap (concave at the neck).

    Exact convex parts: a stack of frusta, one per segment of the revolved outline.
    """
    body_r = rng.uniform(0.028, 0.042)
    height = 2 * body_r * rng.uniform(1.6, 2.3)
    body_h = height * rng.uniform(0.45, 0.6)
    shoulder_h = height * rng.uniform(0.15, 0.22)
    cap_h = height * rng.uniform(0.06, 0.09)
    neck_r = body_r * rng.uniform(0.3, 0.45)
    cap_r = neck_r * rng.uniform(1.1, 1.25)
    fillet = 0.1 * body_r
    u = np.linspace(0.0, 1.0, 12)
    shoulder = np.c_[
        neck_r + (body_r - neck_r) * 0.5 * (1 + np.cos(np.pi * u)), body_h + shoulder_h * u
    ]
    outline = np.vstack(  # the outer surface, bottom to top
        [
            [body_r - fillet, 0.0],
            [body_r, fillet],
            shoulder,
            [neck_r, height - cap_h],
            [cap_r, height - cap_h],
            [cap_r, height - 0.002],
            [cap_r - 0.002, height],
        ]
    )
    mesh = _revolve(np.vstack([[0.0, 0.0], outline, [0.0, height]]))
    # exact convex parts: one frustum per outline segment that rises
    parts = []
    for (r0, z0), (r1, z1) in pairwise(outline):
        if z1 - z0 > 1e-9:
            parts += _revolved_parts(np.array([[0, z0], [r0, z0], [r1, z1], [0, z1]]), 1)
    return mesh, parts


def _mug(rng: Rng) -> Shape:
    """Open cup with wall thickness and a torus-segment handle fused to its side (+x).

    Exact convex parts: the cup floor, :data:`PART_SECTORS` wall sectors and 12 handle
    segments.
    """
    radius = rng.uniform(0.035, 0.045)
    height = radius * rng.uniform(2.1, 2.7)
    wall = rng.uniform(0.003, 0.006)
    bottom = rng.uniform(0.005, 0.009)
    cup = _revolve(
        [(0.0, 0.0), (radius, 0.0), (radius, height), (radius - wall, height),
         (radius - wall, bottom), (0.0, bottom)]
    )
    tube = rng.uniform(0.004, 0.007)  # handle's minor radius
    zc = height * rng.uniform(0.47, 0.53)
    ring_max = min(zc - bottom - tube - 0.002, height - zc - tube - 0.003)
    ring = min(height * rng.uniform(0.3, 0.4), ring_max)  # handle's major radius
    squash = rng.uniform(0.75, 1.0)  # x scale: D-shaped rather than round
    # ring in the xz plane, centred in the middle of the wall so that its cut ends stay
    # inside the wall and never poke into the cup's cavity
    xc = radius - wall / 2
    place = trimesh.transformations.compose_matrix(
        scale=[squash, 1.0, 1.0], translate=[xc, 0.0, zc]
    ) @ trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    torus = trimesh.creation.torus(ring, tube, major_sections=48, minor_sections=16)
    torus.apply_transform(place)
    keep = trimesh.creation.box(
        extents=[ring + tube + 0.01, 2 * tube + 0.02, 2 * (ring + tube) + 0.02]
    )
    keep.apply_translation([xc + (ring + tube + 0.01) / 2, 0.0, zc])
    handle = trimesh.boolean.intersection([torus, keep], engine="manifold")
    mesh = union([cup, handle])

    parts = _revolved_parts(np.array([[0, 0], [radius, 0], [radius, bottom], [0, bottom]]), 1)
    wall_quad = np.array(
        [[radius - wall, bottom], [radius, bottom], [radius, height], [radius - wall, height]]
    )
    parts += _revolved_parts(wall_quad, PART_SECTORS)
    # handle segments: hulls of consecutive tube cross-sections, major angle -90..90 deg
    # (in the torus' own frame, before ``place``), i.e. the half with x >= xc
    phi = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    for t0, t1 in pairwise(np.linspace(-np.pi / 2, np.pi / 2, 13)):
        pts = [
            ((ring + tube * np.cos(phi)) * np.cos(t), (ring + tube * np.cos(phi)) * np.sin(t),
             tube * np.sin(phi))
            for t in (t0, t1)
        ]
        local = np.hstack([np.array(p) for p in pts]).T
        parts.append(trimesh.convex.convex_hull(trimesh.transform_points(local, place)))
    return mesh, parts


def _cylinder_shape(rng: Rng, min_ratio: float = 1 / 2.3) -> Shape:
    """Solid cylinder; height/diameter log-uniform in [min_ratio, 2.3] (shape version 2)."""
    radius = 0.04
    ratio = _log_uniform(rng, min_ratio, 2.3)
    return _cylinder(radius, 2 * radius * ratio, sections=64), None


def _cylinder_shape_v3(rng: Rng) -> Shape:
    """Solid cylinder; height/diameter log-uniform in [1, 2.3] (shape version 3). The diameter
    is then the shortest side, which the size rule puts at 60-78 mm: inside the 85 mm stroke.
    Version 2's flatter ones became 88-150 mm wide and stand on their base, where only
    off-centre chords near the friction limit fit between the fingers (models/README.md)."""
    return _cylinder_shape(rng, min_ratio=1.0)


def _cuboid(rng: Rng) -> Shape:
    """Box with random aspect: every side ratio at most 2.3."""
    sides = [0.06 * _log_uniform(rng, 1.0, 2.3) for _ in range(3)]
    return trimesh.creation.box(extents=sides), None


def _tissue_box(rng: Rng) -> Shape:
    """Flat box (x longest) with a shallow elliptic slot recessed into its top face."""
    height = rng.uniform(0.07, 0.1)
    length = height * rng.uniform(1.2, 2.3)
    width = height * rng.uniform(1.0, min(1.6, length / height))
    box = trimesh.creation.box(extents=[length, width, height])
    slot_a = length * rng.uniform(0.25, 0.35)
    slot_b = max(width * rng.uniform(0.06, 0.12), 0.004)
    depth = height * rng.uniform(0.08, 0.15)
    slot = _cylinder(1.0, 2 * depth, sections=40)
    slot.apply_scale([slot_a, slot_b, 1.0])
    slot.apply_translation([0.0, 0.0, height / 2])
    return trimesh.boolean.difference([box, slot], engine="manifold"), None


def _soda_can(rng: Rng) -> Shape:
    """Can: domed bottom on a foot ring, tapered neck, rim lip and a recessed lid."""
    radius = rng.uniform(0.026, 0.034)
    height = 2 * radius * rng.uniform(1.3, 2.2)
    dome = 0.08 * radius
    foot_in, foot_out = 0.72 * radius, 0.8 * radius
    base_h = 0.18 * radius
    neck_h = 0.25 * radius
    neck_r = 0.86 * radius
    rim_w, lid_depth = 0.06 * radius, 0.12 * radius
    r = np.linspace(0.0, foot_in, 8)
    dome_pts = np.c_[r, dome * (1 - (r / foot_in) ** 2)]
    profile = np.vstack(
        [
            dome_pts,
            [foot_out, 0.0],
            [radius, base_h],
            [radius, height - neck_h],
            [neck_r, height - 0.03 * radius],
            [neck_r, height],
            [neck_r - rim_w, height],
            [neck_r - rim_w, height - lid_depth],
            [0.0, height - lid_depth],
        ]
    )
    return _revolve(profile), None


def _toy_car(rng: Rng) -> Shape:
    """Chunky toy car: body box + cabin box + four wheels, fused by a boolean union."""
    length = rng.uniform(0.10, 0.14)
    width = length * rng.uniform(0.45, 0.6)
    wheel_r = length * rng.uniform(0.12, 0.16)
    wheel_w = width * rng.uniform(0.18, 0.25)
    body_h = length * rng.uniform(0.22, 0.3)
    body_z0 = 0.6 * wheel_r
    cabin_l = length * rng.uniform(0.4, 0.6)
    cabin_w = width * rng.uniform(0.8, 0.95)
    cabin_h = length * rng.uniform(0.17, 0.25)
    cabin_x = length * rng.uniform(-0.1, 0.05)
    parts = [
        _translated(
            trimesh.creation.box(extents=[length, width, body_h]),
            (0.0, 0.0, body_z0 + body_h / 2),
        ),
        _translated(
            trimesh.creation.box(extents=[cabin_l, cabin_w, cabin_h + 0.002]),
            (cabin_x, 0.0, body_z0 + body_h + cabin_h / 2 - 0.001),
        ),
    ]
    axle_x = length / 2 - 1.2 * wheel_r
    to_y_axis = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            wheel = _cylinder(wheel_r, wheel_w, sections=32)
            wheel.apply_transform(to_y_axis)
            wheel.apply_translation([sx * axle_x, sy * width / 2, wheel_r])
            parts.append(wheel)
    return union(parts), parts  # the primitives are exact convex parts


BUILDERS: dict[str, Callable[[Rng], Shape]] = {
    "bowl": _bowl,
    "bottle": _bottle,
    "mug": _mug,
    "cylinder": _cylinder_shape,
    "cuboid": _cuboid,
    "tissue_box": _tissue_box,
    "soda_can": _soda_can,
    "toy_car": _toy_car,
}
assert tuple(BUILDERS) == CATEGORIES

#: Shape versions and what each changes against the one before: 2, the label sets up to
#: labels/gpnet_v2; 3, cylinders no flatter than they are wide (:func:`_cylinder_shape_v3`).
SHAPE_VERSIONS = (2, 3)
_BUILDERS_V3 = {**BUILDERS, "cylinder": _cylinder_shape_v3}


def _builder(category: str, shape_version: int) -> Callable[[Rng], Shape]:
    return (_BUILDERS_V3 if shape_version >= 3 else BUILDERS)[category]


# ----------------------------------------------------------------------------- pipeline


def size_rule_scale_range(extents: Iterable[float]) -> tuple[float, float]:
    """Uniform scales that satisfy the paper's size rule (with :data:`SIZE_MARGIN`).

    Returns ``(lo, hi)``; empty (lo > hi) when the aspect is too large.
    """
    e = np.asarray(list(extents), dtype=float)
    lo = MIN_SIDE * (1 + SIZE_MARGIN) / e.min()
    hi = MAX_SIDE * (1 - SIZE_MARGIN) / e.max()
    return float(lo), float(hi)


def sample_shape(
    category: str, seed: int, shape_version: int = 2
) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh] | None, Rng]:
    """Build the normalised mesh of ``(category, seed)`` in the MODEL FRAME, as shape version
    ``shape_version`` (:data:`SHAPE_VERSIONS`) builds it.

    Returns the mesh (metres, centre of mass at the origin), its exact convex parts in
    the same frame when the builder knows them (else None), and the generator positioned
    after the shape draws (mass and friction are drawn from it next).
    """
    if shape_version not in SHAPE_VERSIONS:
        raise ValueError(f"shape_version must be one of {SHAPE_VERSIONS}, got {shape_version}")
    if category in FAMILY_BUILDERS:
        rng = category_rng(category, seed)
        mesh, parts = FAMILY_BUILDERS[category](rng)
        if not is_solid(mesh):
            raise RuntimeError(f"{category} seed {seed}: generated mesh is not watertight")
        return _normalised(mesh, parts, family_scale(category, mesh.extents, rng)) + (rng,)
    if category not in BUILDERS:
        raise ValueError(f"unknown category {category!r}; expected one of {CATEGORIES + FAMILIES}")
    rng = category_rng(category, seed)
    for _ in range(50):
        mesh, parts = _builder(category, shape_version)(rng)
        e = np.asarray(mesh.extents)
        if e.max() / e.min() <= MAX_ASPECT:
            break
    else:  # the samplers are built to make this unreachable
        raise RuntimeError(f"{category}: no shape within aspect {MAX_ASPECT} after 50 draws")
    if not is_solid(mesh):
        raise RuntimeError(f"{category} seed {seed}: generated mesh is not watertight")
    lo, hi = size_rule_scale_range(mesh.extents)
    # Within the paper's size rule, favour the small end: the 2F-85 opens to 85 mm, and an
    # object whose every cross-section is wider than that has no grasp but on thin parts.
    scale = rng.uniform(lo, min(hi, lo * SMALL_END_SPAN))
    return _normalised(mesh, parts, scale) + (rng,)


def _normalised(mesh: trimesh.Trimesh, parts: list[trimesh.Trimesh] | None,
                scale: float) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh] | None]:
    """Scale uniformly and move the centre of mass (uniform density) to the origin."""
    mesh.apply_scale(scale)
    offset = -mesh.center_mass
    mesh.apply_translation(offset)
    if parts is not None:
        parts = [p.copy() for p in parts]
        for p in parts:
            p.apply_scale(scale)
            p.apply_translation(offset)
    return mesh, parts


def sample_mesh(category: str, seed: int) -> trimesh.Trimesh:
    """The normalised mesh of ``(category, seed)`` in the MODEL FRAME (see sample_shape)."""
    return sample_shape(category, seed)[0]


def object_name(category: str, seed: int) -> str:
    """Filesystem-safe object name, e.g. ``mug_0003``."""
    return f"{category}_{seed:04d}"


def generate_object(
    category: str, seed: int, out_dir: Path, *, decompose: bool = True, shape_version: int = 2
) -> ObjectModel:
    """Generate one object, write its mesh, collision parts and JSON into ``out_dir``.

    Args:
        category: one of :data:`~gpnet_ros.objects.model.CATEGORIES` or of
            :data:`~gpnet_ros.objects.families.FAMILIES`.
        seed: non-negative integer; the same (category, seed) gives the same object.
        out_dir: folder for ``<name>.obj``, ``<name>.json`` and ``collision/``.
        decompose: write convex collision parts (see the module docstring); when
            False the model's ``collision_paths`` is empty.
        shape_version: which builders (:data:`SHAPE_VERSIONS`); 2 by default.

    Returns the model, also written as ``<out_dir>/<name>.json``.
    """
    out_dir = Path(out_dir)
    mesh, known_parts, rng = sample_shape(category, seed, shape_version)
    density = rng.uniform(*DENSITY_RANGE)
    mass = float(np.clip(density * mesh.volume, *MASS_RANGE))
    friction = float(rng.uniform(*FRICTION_RANGE))
    name = object_name(category, seed)
    mesh_path = export_obj(mesh, out_dir / f"{name}.obj")
    parts: tuple[Path, ...] = ()
    if decompose and known_parts is not None:
        key = hashlib.sha256(mesh_path.read_bytes() + b"|procedural parts").hexdigest()[:24]
        parts = store_parts(known_parts, out_dir / "collision" / key, {"source": name})
    elif decompose:
        parts = convex_parts(mesh_path, out_dir / "collision")
    model = ObjectModel(
        name=name,
        category=category,
        mesh_path=mesh_path,
        collision_paths=tuple(parts),
        mass=mass,
        friction=friction,
        extents=extents_of(mesh),
        seed=int(seed),
        source="procedural",
    )
    write_object(model, out_dir)
    return model


def generate_objects(
    out_dir: Path,
    per_category: int,
    seed: int,
    categories: Iterable[str] = CATEGORIES,
    *,
    progress: bool = False,
    decompose: bool = True,
    shape_version: int = 2,
) -> list[ObjectModel]:
    """Generate ``per_category`` objects of every category into ``out_dir`` (builders of
    ``shape_version``).

    Object ``i`` of a category gets the seed ``seed * 1000 + i`` (so runs with different
    ``seed`` never share objects); ``per_category`` must be at most 1000.
    """
    categories = tuple(categories)
    unknown = [c for c in categories if c not in BUILDERS and c not in FAMILY_BUILDERS]
    if unknown:
        raise ValueError(f"unknown categories {unknown}; expected some of {CATEGORIES + FAMILIES}")
    if not 0 <= per_category <= 1000:
        raise ValueError(f"per_category must be in [0, 1000], got {per_category}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    jobs = [(c, seed * 1000 + i) for c in categories for i in range(per_category)]
    if progress:
        jobs = Progress(jobs, desc="objects", unit="obj")
    return [generate_object(c, s, out_dir, decompose=decompose, shape_version=shape_version) for c, s in jobs]
