"""Antipodal grasp-candidate sampling on a mesh (GPNet paper, appendix "The Dataset Acquisition
Framework": sampling of grasp candidates and data clean-up).

Procedure
---------
1. Sample ``c1`` uniformly (area-weighted) on the mesh surface; ``n1`` is the outward normal of
   its face.
2. Sample a direction ``v`` uniformly over the solid angle of the friction cone about the inward
   normal ``-n1`` (half-angle ``alpha = arctan(gamma)``).
3. Cast a ray from ``c1`` along ``v``; the points where it leaves the solid (hit face normal
   ``n2`` with ``n2 . v > 0``) within ``max_width`` are the candidates for ``c2 = c1 + eta* v``
   (:func:`ray_exits`; hits closer than ``1e-6 * mesh.scale`` are ignored). On a convex object
   that is the first hit; on a hollow one (mug, bowl) the ray leaves the inner wall first and
   the far outer wall later: one of the exits that passes step 4 is chosen uniformly, so both
   wall grasps and whole-object grasps are sampled.
4. Keep the pair iff, with ``v = (c2 - c1) / |c2 - c1|``::

       v . (-n1) >= cos(arctan(gamma))   and   v . n2 >= cos(arctan(gamma))
       min_width < |c2 - c1| <= max_width

   i.e. the line of the contacts lies inside both friction cones (angle to the inward normal at
   ``c1`` and to the inward normal ``-n2`` at ``c2`` at most ``arctan(gamma)``; how this reads
   the paper's printed inequality: docs/DESIGN_NOTES.md, gpnet_ros/data/candidates.py).
5. Oversample, filter and repeat in batches until ``num_pairs`` pairs or ``max_rounds`` rounds.

Rays are intersected with all triangles by a vectorised plane / barycentric test
(:func:`first_ray_hits`; numpy only: ``mesh.ray`` needs the optional ``rtree`` / ``embree``
packages, which are not dependencies of this project). Cost grows with rays x faces (timings:
docs/DESIGN_NOTES.md, gpnet_ros/data/candidates.py).

Then :func:`expand_pitch` samples the free pitch angle ``phi`` for each pair,
:func:`drop_near_ground` removes candidates whose contacts are too close to the table and
:func:`remove_near_duplicates` thins near-identical grasps (jaw-symmetric).
:func:`sample_grasp_candidates` chains the first three and converts to poses with
:func:`gpnet_ros.core.grasp_geometry.contacts_to_pose`.

Frames and units: metres, radians; everything in the mesh's frame. For the ground rule the mesh
must already be placed in the world / object frame with the table plane at ``z = 0``
(docs/ARCHITECTURE.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple, Union

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from gpnet_ros.data.ferrari_canny import tangent_basis
from gpnet_ros.core.grasp_geometry import GraspPoses, contacts_to_pose, rotation_angle
from gpnet_ros.gripper.spec import STROKE

RngLike = Union[np.random.Generator, int, None]

#: Ray hits closer than this times ``mesh.scale`` to the ray origin are ignored.
RAY_EPSILON_REL = 1e-6
#: Barycentric slack so that rays through a shared edge hit at least one face.
_BARY_TOL = 1e-9
#: Largest rays x faces block evaluated at once by the ray caster.
_BLOCK = 1 << 20


@dataclass(frozen=True, eq=False)
class ContactPairs:
    """``N`` antipodal contact pairs on a mesh (mesh frame, metres).

    Attributes:
        c1: ``(N, 3)`` first contacts (where the sampled ray entered).
        c2: ``(N, 3)`` second contacts (where it left the solid).
        n1: ``(N, 3)`` OUTWARD unit face normals at ``c1``.
        n2: ``(N, 3)`` OUTWARD unit face normals at ``c2``.
        widths: ``(N,)`` ``|c2 - c1|``.
    """

    c1: np.ndarray
    c2: np.ndarray
    n1: np.ndarray
    n2: np.ndarray
    widths: np.ndarray

    def __post_init__(self) -> None:
        n = len(np.asarray(self.widths).reshape(-1))
        for name in ("c1", "c2", "n1", "n2"):
            arr = np.asarray(getattr(self, name), dtype=float).reshape(-1, 3)
            if len(arr) != n:
                raise ValueError(f"ContactPairs.{name} has {len(arr)} rows, widths has {n}")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "widths", np.asarray(self.widths, dtype=float).reshape(-1))

    def __len__(self) -> int:
        return len(self.widths)

    @property
    def axes(self) -> np.ndarray:
        """``(N, 3)`` unit closing axes ``(c2 - c1) / width``."""
        return (self.c2 - self.c1) / self.widths[:, None]

    def subset(self, idx) -> "ContactPairs":
        """Rows picked by ``idx`` (index array, bool mask or slice)."""
        return ContactPairs(self.c1[idx], self.c2[idx], self.n1[idx], self.n2[idx], self.widths[idx])

    @staticmethod
    def empty() -> "ContactPairs":
        z = np.zeros((0, 3))
        return ContactPairs(z, z, z, z, np.zeros(0))

    @staticmethod
    def concatenate(parts: "list[ContactPairs]") -> "ContactPairs":
        if not parts:
            return ContactPairs.empty()
        return ContactPairs(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("c1", "c2", "n1", "n2", "widths"))
        )


@dataclass(frozen=True, eq=False)
class GraspCandidates:
    """Grasp candidates built from contact pairs.

    Attributes:
        pairs: the sampled :class:`ContactPairs` (all of them).
        pair_index: ``(M,)`` row of ``pairs`` each candidate comes from.
        phi: ``(M,)`` pitch angle about the closing axis, radians
            (``grasp_geometry`` convention, 0 = most top-down).
        poses: ``GraspPoses`` with ``M`` rows (mesh / world frame).
    """

    pairs: ContactPairs
    pair_index: np.ndarray
    phi: np.ndarray
    poses: GraspPoses

    def __len__(self) -> int:
        return len(self.pair_index)


def antipodal_cos(friction: float) -> float:
    """``cos(arctan(gamma)) = 1 / sqrt(1 + gamma^2)``, the cone's cosine bound."""
    if friction < 0 or not np.isfinite(friction):
        raise ValueError(f"friction must be finite and >= 0, got {friction}")
    return 1.0 / np.sqrt(1.0 + friction * friction)


def antipodal_mask(
    c1: np.ndarray, c2: np.ndarray, n1: np.ndarray, n2: np.ndarray, friction: float
) -> np.ndarray:
    """The antipodal test of the module docstring (outward normals).

    Args:
        c1, c2: ``(N, 3)`` contacts; n1, n2: ``(N, 3)`` outward unit normals.
        friction: ``gamma``.
    Returns:
        bool ``(N,)``: ``v.(-n1) >= cos(arctan gamma)`` and
        ``v.n2 >= cos(arctan gamma)`` with ``v = (c2 - c1)/|c2 - c1|``; False
        for zero width.
    """
    d = np.asarray(c2, float) - np.asarray(c1, float)
    w = np.linalg.norm(d, axis=1)
    ok = w > 0
    v = d / np.where(ok, w, 1.0)[:, None]
    cos_a = antipodal_cos(friction)
    return (
        ok
        & (np.einsum("ni,ni->n", v, -np.asarray(n1, float)) >= cos_a)
        & (np.einsum("ni,ni->n", v, np.asarray(n2, float)) >= cos_a)
    )


def sample_cone_directions(axes: np.ndarray, half_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Unit directions uniform over the solid angle of cones about ``axes``.

    ``cos(theta) ~ U[cos(half_angle), 1]``, azimuth ``~ U[0, 2 pi)``.

    Args:
        axes: ``(N, 3)`` unit cone axes.
        half_angle: radians in ``[0, pi/2]``.
        rng: numpy Generator.
    Returns:
        ``(N, 3)`` unit vectors.
    """
    axes = np.asarray(axes, float).reshape(-1, 3)
    n = len(axes)
    cos_t = rng.uniform(np.cos(half_angle), 1.0, n)
    sin_t = np.sqrt(np.clip(1.0 - cos_t * cos_t, 0.0, None))
    psi = rng.uniform(0.0, 2.0 * np.pi, n)
    t1, t2 = tangent_basis(axes)
    d = cos_t[:, None] * axes + sin_t[:, None] * (np.cos(psi)[:, None] * t1 + np.sin(psi)[:, None] * t2)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def first_ray_hits(
    triangles: np.ndarray, origins: np.ndarray, directions: np.ndarray, t_min: float
) -> Tuple[np.ndarray, np.ndarray]:
    """Nearest triangle hit beyond ``t_min`` for each ray.

    Plane intersection ``t = (N.v0 - N.o) / (N.d)`` per ray and face, then
    barycentric coordinates of the hit from the dual basis of the edges
    ``(e1, e2)``; the ray x face products are matrix products, in blocks.

    Args:
        triangles: ``(F, 3, 3)`` triangle vertices.
        origins: ``(R, 3)`` ray origins; directions: ``(R, 3)`` unit directions.
        t_min: hits with ray parameter ``t <= t_min`` are ignored (metres).
    Returns:
        ``t`` ``(R,)`` (``inf`` where nothing is hit) and face index ``(R,)``
        (``-1`` where nothing is hit).
    """
    tri = np.asarray(triangles, float).reshape(-1, 3, 3)
    o = np.asarray(origins, float).reshape(-1, 3)
    d = np.asarray(directions, float).reshape(-1, 3)
    n_rays, n_faces = len(o), len(tri)
    best_t = np.full(n_rays, np.inf)
    best_f = np.full(n_rays, -1, dtype=np.int64)
    if n_rays == 0 or n_faces == 0:
        return best_t, best_f
    v0 = tri[:, 0]
    e1 = tri[:, 1] - v0
    e2 = tri[:, 2] - v0
    normal = np.cross(e1, e2)  # (F,3), length = 2 * area
    g11 = np.einsum("fi,fi->f", e1, e1)
    g12 = np.einsum("fi,fi->f", e1, e2)
    g22 = np.einsum("fi,fi->f", e2, e2)
    gdet = g11 * g22 - g12 * g12
    valid_face = gdet > 1e-24 * np.maximum(g11 * g22, 1e-300)
    gdet = np.where(valid_face, gdet, 1.0)
    # dual basis: a.e1 = 1, a.e2 = 0, b.e1 = 0, b.e2 = 1
    a = (g22[:, None] * e1 - g12[:, None] * e2) / gdet[:, None]
    b = (g11[:, None] * e2 - g12[:, None] * e1) / gdet[:, None]
    nv0 = np.einsum("fi,fi->f", normal, v0)
    av0 = np.einsum("fi,fi->f", a, v0)
    bv0 = np.einsum("fi,fi->f", b, v0)
    nlen = np.linalg.norm(normal, axis=1)
    fstep = min(n_faces, 1 << 14)
    rstep = max(1, _BLOCK // fstep)
    for f0 in range(0, n_faces, fstep):
        fs = slice(f0, f0 + fstep)
        for r0 in range(0, n_rays, rstep):
            rs = slice(r0, r0 + rstep)
            nd = d[rs] @ normal[fs].T  # (r,f)
            ok = (np.abs(nd) > 1e-12 * nlen[None, fs]) & valid_face[None, fs]
            t = (nv0[None, fs] - o[rs] @ normal[fs].T) / np.where(ok, nd, 1.0)
            u = o[rs] @ a[fs].T + t * (d[rs] @ a[fs].T) - av0[None, fs]
            w = o[rs] @ b[fs].T + t * (d[rs] @ b[fs].T) - bv0[None, fs]
            hit = ok & (t > t_min) & (u >= -_BARY_TOL) & (w >= -_BARY_TOL) & (u + w <= 1.0 + _BARY_TOL)
            t = np.where(hit, t, np.inf)
            j = np.argmin(t, axis=1)
            tj = t[np.arange(len(j)), j]
            better = tj < best_t[rs]
            best_t[rs] = np.where(better, tj, best_t[rs])
            best_f[rs] = np.where(better, j + f0, best_f[rs])
    return best_t, best_f


def ray_exits(
    mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, t_min: float, max_t: float,
    max_exits: int = 3,
) -> Tuple[np.ndarray, np.ndarray]:
    """Points where each ray LEAVES the solid (hit face normal . d > 0), nearest first, up to
    ``max_exits`` per ray and no farther than ``max_t``.

    A ray from the outer wall of a mug first leaves the solid at the inner wall, enters the
    cavity's far wall and leaves again at the far outer wall: both exits are contacts a
    parallel-jaw gripper can close on (the wall, or the whole cup).

    Returns ``t`` ``(R, max_exits)`` (``inf`` where there is no further exit) and the exit
    faces ``(R, max_exits)`` (``-1`` there).
    """
    o = np.asarray(origins, float).reshape(-1, 3)
    d = np.asarray(directions, float).reshape(-1, 3)
    normals = np.asarray(mesh.face_normals, float)
    n = len(o)
    t_out = np.full((n, max_exits), np.inf)
    f_out = np.full((n, max_exits), -1, dtype=np.int64)
    offset = np.zeros(n)
    found = np.zeros(n, dtype=np.int64)
    active = np.arange(n)
    for _ in range(2 * max_exits):  # exits and entries alternate along a ray
        if len(active) == 0:
            break
        t, f = first_ray_hits(mesh.triangles, o[active] + offset[active, None] * d[active], d[active], t_min)
        t_abs = offset[active] + t
        hit = (f >= 0) & (t_abs <= max_t)
        exit_ = hit & (np.einsum("ni,ni->n", normals[np.maximum(f, 0)], d[active]) > 0.0)
        rows = active[exit_]
        t_out[rows, found[rows]] = t_abs[exit_]
        f_out[rows, found[rows]] = f[exit_]
        found[rows] += 1
        offset[active[hit]] = t_abs[hit]
        active = active[hit & (found[active] < max_exits)]
    return t_out, f_out


def _sample_batch(
    mesh: trimesh.Trimesh,
    count: int,
    friction: float,
    max_width: float,
    min_width: float,
    rng: np.random.Generator,
) -> ContactPairs:
    """One round: ``count`` rays, the pairs that pass every test. Where a ray leaves the solid
    more than once within ``max_width`` (hollow or concave objects), one of its antipodal exits
    is picked uniformly at random."""
    seed = int(rng.integers(0, 2**63 - 1))
    c1, face1 = trimesh.sample.sample_surface(mesh, count, seed=seed)
    c1 = np.asarray(c1, float)
    normals = np.asarray(mesh.face_normals, float)
    n1 = normals[face1]
    v = sample_cone_directions(-n1, np.arctan(friction), rng)
    t, face2 = ray_exits(mesh, c1, v, RAY_EPSILON_REL * float(mesh.scale), max_width)
    k = t.shape[1]
    c2 = c1[:, None, :] + np.where(np.isfinite(t), t, 0.0)[..., None] * v[:, None, :]  # (R,k,3)
    n2 = normals[np.maximum(face2, 0)]  # (R,k,3)
    widths = np.linalg.norm(c2 - c1[:, None, :], axis=2)
    ok = (face2 >= 0) & (widths > max(min_width, 0.0)) & (widths <= max_width)
    ok &= antipodal_mask(np.repeat(c1, k, 0), c2.reshape(-1, 3), np.repeat(n1, k, 0), n2.reshape(-1, 3),
                         friction).reshape(-1, k)
    # pick one valid exit per ray, uniformly among its valid ones
    score = np.where(ok, rng.random(ok.shape), -1.0)
    j = np.argmax(score, axis=1)
    rows = np.nonzero(ok.any(axis=1))[0]
    j = j[rows]
    return ContactPairs(c1[rows], c2[rows, j], n1[rows], n2[rows, j], widths[rows, j])


def sample_antipodal_pairs(
    mesh: trimesh.Trimesh,
    friction: float,
    num_pairs: int,
    rng: RngLike = None,
    max_width: float = STROKE,
    min_width: float = 0.0,
    max_rounds: int = 10,
    max_batch: int = 4096,
) -> ContactPairs:
    """Sample antipodal contact pairs on a closed, outward-wound mesh.

    See the module docstring for the procedure and the exact test.

    Args:
        mesh: the object, mesh frame, metres; face normals must point outward.
        friction: Coulomb coefficient ``gamma >= 0``.
        num_pairs: pairs wanted.
        rng: numpy Generator or seed; all randomness comes from it, so the same
            seed gives the same pairs.
        max_width: largest kept ``|c2 - c1|`` (gripper stroke), inclusive.
        min_width: kept widths are strictly larger than this.
        max_rounds: at most this many oversampled rounds of rays.
        max_batch: at most this many rays per round.
    Returns:
        :class:`ContactPairs` with at most ``num_pairs`` rows (fewer if the
        rounds run out, e.g. an object wider than ``max_width`` everywhere
        gives none).
    """
    rng = np.random.default_rng(rng)
    if num_pairs <= 0 or len(mesh.faces) == 0:
        return ContactPairs.empty()
    antipodal_cos(friction)  # validates friction
    parts = []
    found = 0
    rate = 0.5  # guess of the kept fraction, updated each round
    for _ in range(max_rounds):
        need = num_pairs - found
        if need <= 0:
            break
        count = int(np.clip(np.ceil(1.2 * need / max(rate, 0.01)), 64, max_batch))
        batch = _sample_batch(mesh, count, friction, max_width, min_width, rng)
        parts.append(batch)
        found += len(batch)
        rate = 0.5 * rate + 0.5 * len(batch) / count
    pairs = ContactPairs.concatenate(parts)
    return pairs.subset(slice(0, num_pairs))


def expand_pitch(
    pairs: Union[ContactPairs, int], num_pitch: int, rng: RngLike = None, half_range: float = np.pi
) -> Tuple[np.ndarray, np.ndarray]:
    """Pitch angles for each pair, stratified over ``[-half_range, half_range)``.

    Pair ``i`` gets ``phi_ik = -h + 2 h (k + u_i) / num_pitch`` for
    ``k = 0..num_pitch-1`` with one random offset ``u_i ~ U[0, 1)`` per pair
    (``h = half_range``). ``half_range = pi/2`` keeps every approach at or above
    the horizontal (phi = 0 is the most top-down one); approaches from under the
    table plane only ever collide with it.

    Args:
        pairs: :class:`ContactPairs` (or their number ``N``).
        num_pitch: angles per pair, ``>= 1``.
        rng: numpy Generator or seed.
        half_range: in ``(0, pi]``.
    Returns:
        ``pair_index`` ``(M,)`` int and ``phi`` ``(M,)`` radians in
        ``[-h, h)``, ``M = N * num_pitch``, grouped by pair.
    """
    if num_pitch < 1:
        raise ValueError(f"num_pitch must be >= 1, got {num_pitch}")
    if not 0.0 < half_range <= np.pi:
        raise ValueError(f"half_range must be in (0, pi], got {half_range}")
    rng = np.random.default_rng(rng)
    n = pairs if isinstance(pairs, (int, np.integer)) else len(pairs)
    offset = rng.uniform(0.0, 1.0, n)
    k = np.arange(num_pitch)
    phi = -half_range + 2.0 * half_range * (k[None, :] + offset[:, None]) / num_pitch
    phi = np.where(phi >= np.pi, phi - 2.0 * np.pi, phi)  # guards rounding at the top end
    return np.repeat(np.arange(n), num_pitch), phi.reshape(-1)


def drop_near_ground(
    c1: np.ndarray,
    c2: np.ndarray,
    centres: Optional[np.ndarray] = None,
    rotations: Optional[np.ndarray] = None,
    min_height: float = 0.005,
) -> np.ndarray:
    """Indices of candidates whose contacts are not too close to the ground.

    Rule: keep candidate ``i`` iff ``c1[i].z >= min_height`` and
    ``c2[i].z >= min_height`` (and ``centres[i].z >= min_height`` when given),
    in the world / object frame with the table plane at ``z = 0``. Rotations
    are not used: grasps whose gripper would hit the table (e.g. approaching
    from below) are left to the physics collision check, as in the paper.

    Args:
        c1, c2: ``(N, 3)`` contacts, world frame, metres.
        centres: optional ``(N, 3)`` grasp centres.
        rotations: optional ``(N, 3, 3)``; accepted for a uniform call
            signature, unused.
        min_height: metres.
    Returns:
        ``(K,)`` int indices of the kept candidates, ascending.
    """
    del rotations
    z = np.minimum(np.asarray(c1, float).reshape(-1, 3)[:, 2], np.asarray(c2, float).reshape(-1, 3)[:, 2])
    if centres is not None:
        z = np.minimum(z, np.asarray(centres, float).reshape(-1, 3)[:, 2])
    return np.nonzero(z >= min_height)[0]


def remove_near_duplicates(
    centres: np.ndarray,
    rotations: np.ndarray,
    dist_thresh: float,
    angle_thresh: float,
    scores: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Greedy removal of near-identical grasps.

    Two grasps are duplicates when their centres are within ``dist_thresh``
    and their jaw-symmetric geodesic angle
    (:func:`gpnet_ros.core.grasp_geometry.rotation_angle`: the smaller angle to
    ``R`` and to ``R`` turned 180 deg about its z) is within ``angle_thresh``
    (both inclusive). Grasps are visited by decreasing score (input order when
    ``scores`` is None, ties in input order); a visited grasp that is not yet
    removed is kept and removes its duplicates. Neighbours come from a KD-tree
    on the centres, queried only for kept grasps.

    Args:
        centres: ``(N, 3)`` metres; rotations: ``(N, 3, 3)`` grasp frames.
        dist_thresh: metres; angle_thresh: radians.
        scores: optional ``(N,)``, higher is better.
    Returns:
        ``(K,)`` int indices of the kept grasps in visiting order (ascending
        when ``scores`` is None).
    """
    c = np.asarray(centres, float).reshape(-1, 3)
    R = np.asarray(rotations, float).reshape(-1, 3, 3)
    if len(R) != len(c):
        raise ValueError(f"centres ({len(c)}) and rotations ({len(R)}) differ in length")
    if len(c) == 0:
        return np.zeros(0, dtype=np.int64)
    if scores is None:
        order = np.arange(len(c))
    else:
        s = np.asarray(scores, float).reshape(-1)
        if len(s) != len(c):
            raise ValueError(f"scores ({len(s)}) and centres ({len(c)}) differ in length")
        order = np.argsort(-s, kind="stable")
    tree = cKDTree(c)
    removed = np.zeros(len(c), dtype=bool)
    keep = []
    for i in order:
        if removed[i]:
            continue
        keep.append(i)
        removed[i] = True
        nb = np.asarray(tree.query_ball_point(c[i], dist_thresh), dtype=np.int64)
        nb = nb[~removed[nb]]
        if nb.size:
            ang = np.atleast_1d(rotation_angle(R[i], R[nb]))
            removed[nb[ang <= angle_thresh]] = True
    return np.asarray(keep, dtype=np.int64)


def sample_grasp_candidates(
    mesh: trimesh.Trimesh,
    friction: float,
    num_pairs: int,
    num_pitch: int,
    rng: RngLike = None,
    max_width: float = STROKE,
    min_width: float = 0.0,
    min_height: float = 0.005,
    pitch_half_range: float = np.pi,
) -> GraspCandidates:
    """Pairs -> pitch angles -> poses -> ground filter, for a mesh placed on the table.

    Args:
        mesh: object in the world / object frame (table at ``z = 0``), metres.
        friction: ``gamma``.
        num_pairs: contact pairs to sample (:func:`sample_antipodal_pairs`).
        num_pitch: pitch angles per pair (:func:`expand_pitch`).
        rng: numpy Generator or seed.
        max_width, min_width: see :func:`sample_antipodal_pairs`.
        min_height: see :func:`drop_near_ground`.
        pitch_half_range: see :func:`expand_pitch`.
    Returns:
        :class:`GraspCandidates`.
    """
    rng = np.random.default_rng(rng)
    pairs = sample_antipodal_pairs(mesh, friction, num_pairs, rng, max_width=max_width, min_width=min_width)
    idx, phi = expand_pitch(pairs, num_pitch, rng, pitch_half_range)
    keep = drop_near_ground(pairs.c1[idx], pairs.c2[idx], min_height=min_height)
    idx, phi = idx[keep], phi[keep]
    if len(idx):
        poses = contacts_to_pose(pairs.c1[idx], pairs.c2[idx], phi)
    else:
        poses = GraspPoses(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0))
    return GraspCandidates(pairs, idx, phi, poses)


__all__ = [
    "RAY_EPSILON_REL",
    "ContactPairs",
    "GraspCandidates",
    "antipodal_cos",
    "antipodal_mask",
    "sample_cone_directions",
    "first_ray_hits",
    "ray_exits",
    "sample_antipodal_pairs",
    "expand_pitch",
    "drop_near_ground",
    "remove_near_duplicates",
    "sample_grasp_candidates",
]
