"""Procedural shape families beyond the paper's eight categories, to widen what the network
sees in training: superquadrics, unions of primitives, extruded polygons, revolved profiles,
objects with handles, rings and holed plates, thin plates and sticks.

Every builder returns a watertight nominal mesh and its exact convex parts (the pieces it was
built from), as the builders of :mod:`~gpnet_ros.objects.procedural` do. Sizes are not held
to the paper's size rule (plates and sticks are thinner than 60 mm on purpose):
:func:`family_scale` draws the longest side and keeps one side within the gripper's stroke.
"""
from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise

import numpy as np
import trimesh

from .meshio import union

Rng = np.random.Generator
Shape = tuple[trimesh.Trimesh, list[trimesh.Trimesh]]

#: Longest side of a family object is drawn uniformly from this range (m).
LONGEST_SIDE = (0.06, 0.15)
#: The shortest side is at most this (m), so that the 85 mm stroke closes on some part.
MAX_SHORTEST_SIDE = 0.072
#: Angular resolution of revolved shapes (the sectors of their convex parts divide it).
SECTIONS = 48
PART_SECTORS = 16


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


def _signed_pow(x: np.ndarray, e: float) -> np.ndarray:
    return np.sign(x) * np.abs(x) ** e


def superquadric(rng: Rng) -> Shape:
    """Convex superellipsoid: semi-axes up to 3:1, shape exponents in [0.25, 1.8] (box-like
    to octahedron-like; exponents at most 2 keep it convex, so it is its own convex part)."""
    a = 0.04 * np.exp(rng.uniform(np.log(1 / 3), 0.0, size=3))
    e1, e2 = rng.uniform(0.25, 1.8, size=2)
    # an icosphere's vertices moved onto the surface along their (eta, omega) angles: the
    # sphere's closed triangulation carries over (a hull of the points is not always closed)
    mesh = trimesh.creation.icosphere(subdivisions=3)
    x, y, z = mesh.vertices.T
    eta, omega = np.arcsin(np.clip(z, -1.0, 1.0)), np.arctan2(y, x)
    ce = np.cos(eta)
    mesh.vertices = np.stack([a[0] * _signed_pow(ce, e1) * _signed_pow(np.cos(omega), e2),
                              a[1] * _signed_pow(ce, e1) * _signed_pow(np.sin(omega), e2),
                              a[2] * _signed_pow(np.sin(eta), e1)], axis=-1)
    return mesh, [mesh.copy()]


def _primitive(rng: Rng, size: float) -> trimesh.Trimesh:
    kind = rng.integers(4)
    if kind == 0:
        return trimesh.creation.box(extents=size * rng.uniform(0.35, 1.0, size=3))
    if kind == 1:
        return trimesh.creation.cylinder(radius=size * rng.uniform(0.15, 0.45), height=size * rng.uniform(0.4, 1.0),
                                         sections=32)
    if kind == 2:
        return trimesh.creation.icosphere(subdivisions=2, radius=size * rng.uniform(0.2, 0.45))
    return trimesh.creation.capsule(height=size * rng.uniform(0.3, 0.8), radius=size * rng.uniform(0.12, 0.3),
                                    count=[16, 16])


def primitive_union(rng: Rng) -> Shape:
    """Two to four boxes, cylinders, spheres and capsules, randomly turned, each overlapping
    the ones before it; the primitives are the convex parts."""
    parts: list[trimesh.Trimesh] = []
    for _ in range(int(rng.integers(2, 5))):
        prim = _primitive(rng, 0.08)
        prim.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        if parts:  # centre it on a point of an earlier part's surface: the union stays connected
            anchor = parts[int(rng.integers(len(parts)))]
            prim.apply_translation(anchor.sample(1, seed=int(rng.integers(1 << 31)))[0] - prim.centroid)
        parts.append(prim)
    return union(parts), parts


def _prism(polygon: np.ndarray, height: float) -> trimesh.Trimesh:
    """Closed prism over a polygon (K, 2) that is star-shaped about the origin and runs
    counter-clockwise: caps fanned from the origin, z from 0 to ``height``."""
    k = len(polygon)
    ring = np.vstack([np.c_[polygon, np.zeros(k)], np.c_[polygon, np.full(k, height)]])
    verts = np.vstack([ring, [[0, 0, 0], [0, 0, height]]])
    b, t = 2 * k, 2 * k + 1
    faces = []
    for i in range(k):
        j = (i + 1) % k
        faces += [[i, j, k + j], [i, k + j, k + i], [b, j, i], [t, k + i, k + j]]
    return trimesh.Trimesh(verts, np.array(faces), process=True)


def extrusion(rng: Rng) -> Shape:
    """A random star-shaped polygon (5 to 9 vertices, radii varying up to 3:1) extruded;
    the convex parts are the prisms over its fan triangles."""
    k = int(rng.integers(5, 10))
    angles = np.sort(rng.uniform(0, 2 * np.pi, k))
    angles += np.linspace(0, 2 * np.pi, k, endpoint=False) - angles.mean() + np.pi  # spread out
    angles = np.sort(np.mod(angles, 2 * np.pi))
    if np.diff(np.r_[angles, angles[0] + 2 * np.pi]).max() > 0.999 * np.pi:  # not star-shaped about 0
        angles = np.sort(np.linspace(0, 2 * np.pi, k, endpoint=False) + rng.uniform(-0.4, 0.4, k) * 2 * np.pi / k)
    radii = 0.04 * rng.uniform(0.35, 1.0, k)
    polygon = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    height = rng.uniform(0.02, 0.09)
    mesh = _prism(polygon, height)
    parts = [_hull(np.vstack([np.c_[tri, np.zeros(3)], np.c_[tri, np.full(3, height)]]))
             for tri in (np.array([[0.0, 0.0], polygon[i], polygon[(i + 1) % k]]) for i in range(k))]
    return mesh, parts


def _revolve(profile: np.ndarray) -> trimesh.Trimesh:
    mesh = trimesh.creation.revolve(np.asarray(profile, dtype=float), sections=SECTIONS)
    mesh.merge_vertices()
    return mesh


def _revolved_sectors(piece: np.ndarray, sectors: int) -> list[trimesh.Trimesh]:
    """Hulls of a convex (r, z) polygon revolved about z, one per angular sector."""
    step = SECTIONS // sectors
    angles = 2 * np.pi * np.arange(SECTIONS + 1) / SECTIONS
    out = []
    for j in range(sectors):
        a = angles[j * step: (j + 1) * step + 1]
        pts = np.stack([np.outer(np.cos(a), piece[:, 0]), np.outer(np.sin(a), piece[:, 0]),
                        np.broadcast_to(piece[:, 1], (len(a), len(piece)))], axis=-1).reshape(-1, 3)
        out.append(_hull(pts))
    return out


def revolved(rng: Rng) -> Shape:
    """A solid of revolution with a random outline: 4 to 8 knots of radius 30-100 % smoothed
    into necks, lips and feet; the convex parts are the frusta between outline points."""
    height = rng.uniform(0.04, 0.14)
    knots = int(rng.integers(4, 9))
    r_knots = 0.035 * rng.uniform(0.3, 1.0, knots)
    z = np.linspace(0.0, height, 24)
    r = np.interp(z, np.linspace(0.0, height, knots), r_knots)
    r = np.convolve(np.pad(r, 1, mode="edge"), np.ones(3) / 3, mode="valid")
    outline = np.c_[r, z]
    mesh = _revolve(np.vstack([[0.0, 0.0], outline, [0.0, height]]))
    parts = []
    for (r0, z0), (r1, z1) in pairwise(outline):
        parts += _revolved_sectors(np.array([[0, z0], [r0, z0], [r1, z1], [0, z1]]), 1)
    return mesh, parts


def _torus_segments(ring: float, tube: float, t0: float, t1: float, count: int,
                    place: np.ndarray) -> list[trimesh.Trimesh]:
    """Convex hulls of consecutive tube cross-sections of a torus (major radius ``ring``,
    minor ``tube``, in its xy plane) from major angle ``t0`` to ``t1``, moved by ``place``."""
    phi = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    out = []
    pad = 0.15 * (t1 - t0) / count  # neighbours overlap, so that a boolean union fuses them
    for a, b in pairwise(np.linspace(t0, t1, count + 1)):
        a, b = max(a - pad, t0), min(b + pad, t1)
        pts = np.vstack([np.c_[(ring + tube * np.cos(phi)) * np.cos(t), (ring + tube * np.cos(phi)) * np.sin(t),
                               tube * np.sin(phi)] for t in (a, b)])
        out.append(_hull(trimesh.transform_points(pts, place)))
    return out


def handled(rng: Rng) -> Shape:
    """A box or cylinder body with an arched handle on top (a basket, a kettlebell) or on its
    side (a jug); the handle's tube is 4-8 mm thick, leaving a hole a finger passes."""
    w, d, h = 0.08 * rng.uniform(0.45, 1.0, size=3)
    if rng.random() < 0.5:
        body = trimesh.creation.box(extents=[w, d, h])
    else:
        body = trimesh.creation.cylinder(radius=min(w, d) / 2, height=h, sections=32)
    body.apply_translation([0, 0, h / 2])
    tube = rng.uniform(0.004, 0.008)
    if rng.random() < 0.5:  # arch over the top, in the xz plane
        ring = body.extents[0] * rng.uniform(0.3, 0.45)
        place = trimesh.transformations.translation_matrix([0, 0, h - tube]) @ \
            trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
        handle = _torus_segments(ring, tube, 0.0, np.pi, 10, place)
    else:  # on the +x side, a D in the xz plane
        ring = h * rng.uniform(0.25, 0.4)
        half = body.extents[0] / 2
        place = trimesh.transformations.translation_matrix([half - tube, 0, h / 2]) @ \
            trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
        handle = _torus_segments(ring, tube, -np.pi / 2, np.pi / 2, 10, place)
    parts = [body, *handle]
    return union(parts), parts


def ring(rng: Rng) -> Shape:
    """A torus (a ring, a donut) or a plate with a round hole (a washer, a tape roll)."""
    if rng.random() < 0.5:
        major = rng.uniform(0.025, 0.05)
        minor = major * rng.uniform(0.15, 0.45)
        mesh = trimesh.creation.torus(major, minor, major_sections=SECTIONS, minor_sections=16)
        parts = _torus_segments(major, minor, 0.0, 2 * np.pi, 16, np.eye(4))
        return mesh, parts
    outer = rng.uniform(0.03, 0.06)
    inner = outer * rng.uniform(0.3, 0.75)
    height = rng.uniform(0.008, 0.05)
    mesh = trimesh.creation.annulus(r_min=inner, r_max=outer, height=height, sections=SECTIONS)
    quad = np.array([[inner, -height / 2], [outer, -height / 2], [outer, height / 2], [inner, height / 2]])
    return mesh, _revolved_sectors(quad, PART_SECTORS)


def plate(rng: Rng) -> Shape:
    """A thin plate 6-15 mm thick: a box, or a disc (a coaster, a lid)."""
    t = rng.uniform(0.006, 0.015)
    if rng.random() < 0.6:
        mesh = trimesh.creation.box(extents=[0.12 * rng.uniform(0.5, 1.0), 0.12 * rng.uniform(0.3, 0.8), t])
    else:
        mesh = trimesh.creation.cylinder(radius=0.06 * rng.uniform(0.5, 1.0), height=t, sections=SECTIONS)
    return mesh, [mesh.copy()]


def stick(rng: Rng) -> Shape:
    """A stick 8-30 mm thick: a round rod (a marker pen), a square bar or a capsule."""
    length = rng.uniform(0.08, 0.15)
    thick = rng.uniform(0.008, 0.03)
    kind = rng.integers(3)
    if kind == 0:
        mesh = trimesh.creation.cylinder(radius=thick / 2, height=length, sections=24)
    elif kind == 1:
        mesh = trimesh.creation.box(extents=[thick, thick * rng.uniform(1.0, 1.8), length])
    else:
        mesh = trimesh.creation.capsule(height=length - thick, radius=thick / 2, count=[16, 16])
    return mesh, [mesh.copy()]


FAMILY_BUILDERS: dict[str, Callable[[Rng], Shape]] = {
    "superquadric": superquadric,
    "primitive_union": primitive_union,
    "extrusion": extrusion,
    "revolved": revolved,
    "handled": handled,
    "ring": ring,
    "plate": plate,
    "stick": stick,
}
#: The families' category names, in a fixed order.
FAMILIES: tuple[str, ...] = tuple(FAMILY_BUILDERS)


#: Families whose SECOND shortest side must fit the stroke: a solid plate lies flat, and the
#: gripper then closes across one of its two long sides.
MIDDLE_SIDE_FAMILIES = frozenset({"plate"})


def family_scale(family: str, extents: np.ndarray, rng: Rng) -> float:
    """Uniform scale for a nominal shape of ``extents`` (3,): the longest side drawn from
    :data:`LONGEST_SIDE`, lowered when needed so that the shortest side (the middle one for
    :data:`MIDDLE_SIDE_FAMILIES`) is at most :data:`MAX_SHORTEST_SIDE`."""
    e = np.sort(np.asarray(extents, dtype=float))
    scale = rng.uniform(*LONGEST_SIDE) / e[2]
    return float(min(scale, MAX_SHORTEST_SIDE / e[1 if family in MIDDLE_SIDE_FAMILIES else 0]))
