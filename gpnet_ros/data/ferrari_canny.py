"""Ferrari-Canny grasp quality for two-finger grasps (GPNet paper, appendix "Analytic Score
Computation of Grasp Candidates").

Model
-----
At each contact ``c_i`` (i = 1, 2) the friction cone is approximated by ``L`` facets with the
edge forces::

    f_ij = m_i + gamma cos(2 pi j / L) t_i1 + gamma sin(2 pi j / L) t_i2,   j = 1..L

where ``m_i`` is the unit INWARD contact normal (it points into the object: the force a finger
applies pushes into the object) and ``(t_i1, t_i2)`` is an orthonormal tangent basis at ``c_i``
(:func:`tangent_basis`). Each force gives the wrench ``w_ij = [f_ij, c (rho_i x f_ij)]`` with
``rho_i = c_i - z`` (``z`` the centre of mass). With the soft-finger model one more wrench per
contact, ``w_i,L+1 = [0, m_i]`` (a unit torsional moment about the normal), is added. The grasp
wrench space is ``W = ConvexHull`` of these ``2 (L + 1)`` points in 6-D (``2 L`` without soft
fingers).

Score: if the origin is not strictly inside ``W`` (no force closure) the score is ``-1``;
otherwise it is the radius (not its square, as the paper's ``||w||^2 < eps`` would give) of the
largest origin-centred ball in ``W``, i.e. the smallest distance from the origin to the
hyperplanes of the hull facets. A hull that qhull cannot build because the wrenches span fewer
than 6 dimensions (e.g. ``gamma = 0``) cannot contain a 6-D ball, so it also scores ``-1``.

Conventions
-----------
* Units: metres. Wrench components are ``[fx, fy, fz, tx, ty, tz]``: forces are dimensionless
  (unit normal force), torques are multiplied by the scale factor ``c`` so they are
  dimensionless too.
* Normals passed to the functions here are OUTWARD surface normals, exactly as the mesh gives
  them and as :class:`gpnet_ros.data.candidates.ContactPairs` stores them; they are negated
  internally to get ``m_i``. Flipping BOTH normals leaves the score unchanged (why:
  docs/DESIGN_NOTES.md, gpnet_ros/data/ferrari_canny.py): both contacts must use one convention.
* Torque scale ``c`` (the paper's "adaptive parameter to make the torque invariant to the scale
  of the object"): by default ``c = 1 / max_i |rho_i|``, one per grasp, so scaling contacts and
  centre of mass by any factor leaves the score unchanged. ``torque_scale`` overrides it (e.g.
  ``1 / object radius`` to compare grasps of one object on the same footing); if both contacts
  sit at the centre of mass ``c = 1`` (the torques are zero anyway).
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError

#: Score of a grasp that is not force closure.
NOT_FORCE_CLOSURE = -1.0
#: The origin must be at least this far inside every facet to count as
#: strictly inside (wrench units; the hull spans O(1)).
INSIDE_TOL = 1e-10


def tangent_basis(normals: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents ``t1, t2`` with ``(t1, t2, n)`` right-handed.

    ``t1`` is the projection of world x onto the tangent plane (world y where
    ``|n_x| > 0.9``), ``t2 = n x t1``.

    Args:
        normals: ``(N, 3)`` unit normals (any frame).
    Returns:
        ``t1`` ``(N, 3)``, ``t2`` ``(N, 3)`` unit vectors orthogonal to ``n``.
    """
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    helper = np.zeros_like(n)
    use_y = np.abs(n[:, 0]) > 0.9
    helper[~use_y, 0] = 1.0
    helper[use_y, 1] = 1.0
    t1 = helper - np.einsum("ni,ni->n", helper, n)[:, None] * n
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError(f"{name} contains zero-length normals")
    return v / norm


def grasp_wrenches(
    c1: np.ndarray,
    c2: np.ndarray,
    n1: np.ndarray,
    n2: np.ndarray,
    center_of_mass: np.ndarray,
    friction: float,
    num_facets: int = 8,
    torque_scale: Optional[float] = None,
    soft_finger: bool = True,
) -> np.ndarray:
    """Primitive contact wrenches of a batch of two-contact grasps.

    Args:
        c1, c2: ``(N, 3)`` contact points, object frame, metres.
        n1, n2: ``(N, 3)`` OUTWARD surface normals at ``c1``, ``c2`` (normalised
            here).
        center_of_mass: ``(3,)`` or ``(N, 3)`` centre of mass ``z``, same frame.
        friction: Coulomb friction coefficient ``gamma >= 0``.
        num_facets: ``L >= 3`` facets of each friction cone.
        torque_scale: ``c``; ``None`` gives ``1 / max_i |c_i - z|`` per grasp.
        soft_finger: add the torsional wrench ``[0, m_i]`` per contact.
    Returns:
        ``(N, K, 6)`` wrenches ``[f, tau]`` with ``K = 2 (L + 1)`` (soft finger)
        or ``2 L``; rows ``0..L-1`` belong to ``c1``, then ``c2``, then the two
        torsional wrenches.
    """
    if num_facets < 3:
        raise ValueError(f"num_facets must be >= 3, got {num_facets}")
    if friction < 0 or not np.isfinite(friction):
        raise ValueError(f"friction must be finite and >= 0, got {friction}")
    c = np.stack([np.asarray(c1, float), np.asarray(c2, float)], axis=1)  # (N,2,3)
    m = -_unit(np.stack([np.asarray(n1, float), np.asarray(n2, float)], axis=1), "normals")
    if c.ndim != 3 or c.shape[2] != 3 or m.shape != c.shape:
        raise ValueError(f"contacts and normals must be (N, 3) each, got {c.shape}, {m.shape}")
    n = len(c)
    com = np.broadcast_to(np.asarray(center_of_mass, float), (n, 3))

    t1, t2 = tangent_basis(m.reshape(-1, 3))
    t1, t2 = t1.reshape(n, 2, 1, 3), t2.reshape(n, 2, 1, 3)
    ang = 2.0 * np.pi * np.arange(1, num_facets + 1) / num_facets
    cos_j = (friction * np.cos(ang))[None, None, :, None]
    sin_j = (friction * np.sin(ang))[None, None, :, None]
    forces = m[:, :, None, :] + cos_j * t1 + sin_j * t2  # (N,2,L,3)

    rho = c - com[:, None, :]  # (N,2,3)
    if torque_scale is None:
        reach = np.linalg.norm(rho, axis=2).max(axis=1)
        scale = np.where(reach > 1e-12, 1.0 / np.maximum(reach, 1e-12), 1.0)
    else:
        scale = np.full(n, float(torque_scale))
    torques = scale[:, None, None, None] * np.cross(rho[:, :, None, :], forces)
    w = np.concatenate([forces, torques], axis=3).reshape(n, 2 * num_facets, 6)
    if soft_finger:
        torsion = np.concatenate([np.zeros_like(m), m], axis=2)  # (N,2,6)
        w = np.concatenate([w, torsion], axis=1)
    return w


def wrench_space_score(wrenches: np.ndarray, inside_tol: float = INSIDE_TOL) -> float:
    """Ferrari-Canny score of one wrench set.

    Args:
        wrenches: ``(K, 6)`` primitive wrenches.
        inside_tol: the origin counts as inside only if it is more than this
            far inside every facet.
    Returns:
        Distance from the origin to the nearest facet hyperplane of
        ``ConvexHull(wrenches)``, or ``-1`` if the origin is not strictly
        inside or the hull is degenerate (fewer than 6 dimensions).
    """
    try:
        hull = ConvexHull(wrenches)
    except (QhullError, ValueError):
        return NOT_FORCE_CLOSURE
    # equations: [normal (unit, outward), offset]; inside means normal.x + offset <= 0,
    # so the origin's distance to each facet plane is -offset.
    dist = -hull.equations[:, -1].max()
    return float(dist) if dist > inside_tol else NOT_FORCE_CLOSURE


def ferrari_canny_batch(
    c1: np.ndarray,
    c2: np.ndarray,
    n1: np.ndarray,
    n2: np.ndarray,
    com: np.ndarray,
    friction: float,
    num_facets: int = 8,
    torque_scale: Optional[float] = None,
    soft_finger: bool = True,
) -> np.ndarray:
    """Ferrari-Canny scores of ``N`` two-contact grasps.

    Wrenches are built vectorised (:func:`grasp_wrenches`), one qhull call per
    grasp (its cost: docs/DESIGN_NOTES.md).

    Args:
        c1, c2: ``(N, 3)`` contact points, object frame, metres.
        n1, n2: ``(N, 3)`` OUTWARD surface normals at ``c1``, ``c2``.
        com: ``(3,)`` (or ``(N, 3)``) centre of mass, same frame.
        friction: ``gamma >= 0``.
        num_facets, torque_scale, soft_finger: see :func:`grasp_wrenches`.
    Returns:
        ``(N,)`` scores: ``-1`` (no force closure) or the inscribed-ball radius
        ``> 0`` (dimensionless).
    """
    c1 = np.asarray(c1, float).reshape(-1, 3)
    w = grasp_wrenches(
        c1,
        np.asarray(c2, float).reshape(-1, 3),
        np.asarray(n1, float).reshape(-1, 3),
        np.asarray(n2, float).reshape(-1, 3),
        com,
        friction,
        num_facets=num_facets,
        torque_scale=torque_scale,
        soft_finger=soft_finger,
    )
    return np.array([wrench_space_score(wi) for wi in w], dtype=float)


def ferrari_canny(
    contacts: np.ndarray,
    normals: np.ndarray,
    center_of_mass: np.ndarray,
    friction: float,
    num_facets: int = 8,
    torque_scale: Optional[float] = None,
    soft_finger: bool = True,
) -> float:
    """Ferrari-Canny score of one two-contact grasp.

    Args:
        contacts: ``(2, 3)`` contact points ``c1, c2``, object frame, metres.
        normals: ``(2, 3)`` OUTWARD surface normals at the contacts.
        center_of_mass: ``(3,)`` centre of mass, same frame.
        friction: ``gamma >= 0``.
        num_facets: ``L`` facets per friction cone.
        torque_scale: ``c``; ``None`` gives ``1 / max_i |c_i - z|``.
        soft_finger: add the torsional wrenches.
    Returns:
        ``-1`` if not force closure, else the inscribed-ball radius ``> 0``.
    """
    p = np.asarray(contacts, float)
    nn = np.asarray(normals, float)
    if p.shape != (2, 3) or nn.shape != (2, 3):
        raise ValueError(f"contacts and normals must be (2, 3), got {p.shape}, {nn.shape}")
    return float(
        ferrari_canny_batch(
            p[:1], p[1:], nn[:1], nn[1:], center_of_mass, friction,
            num_facets=num_facets, torque_scale=torque_scale, soft_finger=soft_finger,
        )[0]
    )


__all__ = [
    "NOT_FORCE_CLOSURE",
    "INSIDE_TOL",
    "tangent_basis",
    "grasp_wrenches",
    "wrench_space_score",
    "ferrari_canny",
    "ferrari_canny_batch",
]
