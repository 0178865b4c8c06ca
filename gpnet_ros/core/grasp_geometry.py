"""Parallel-jaw grasp geometry for GPNet (ROS-free: numpy + scipy only).

Conventions
-----------
* Units: metres and radians. Quaternions are ``(x, y, z, w)`` everywhere (ROS / PyBullet / scipy
  order), canonicalised to ``w >= 0`` on output.
* Grasp (TCP) frame: origin at the grasp centre, the midpoint between the two contacts; ``+x`` is
  the closing axis, pointing from contact ``c1`` towards ``c2``; ``+z`` is the approach direction
  (from the palm towards the object); ``y = z x x`` (right-handed frame). A rotation matrix ``R``
  has columns ``[x, y, z]`` expressed in the parent (object / world) frame, so
  ``p_parent = R @ p_grasp + centre``.
* Paper parameterisation ``g = (c1, c2, phi)``: ``centre = (c1 + c2) / 2``,
  ``width = |c2 - c1|``, closing axis ``a = (c2 - c1) / width``. ``phi`` rotates the approach
  about the closing axis (right-hand rule about ``+x``); ``phi = 0`` is the most top-down
  approach::

      approach0 = normalize(-z_world - ((-z_world) . a) a)
      approach(phi) = cos(phi) approach0 + sin(phi) (a x approach0)

  Degenerate rule: if the closing axis is (nearly) vertical (the norm of that projection below
  ``1e-6``), the reference is world x instead: ``approach0 = normalize(+x_world - (x_world . a) a)``.
  ``approach0`` jumps where the rule switches over; this only changes how ``phi`` is counted,
  never the poses themselves.
* Jaw symmetry: a grasp and the same grasp turned 180 deg about its own z (``x -> -x``,
  ``y -> -y``) are the same physical grasp; in contact form ``(c1, c2, phi) == (c2, c1, -phi)``
  (why: docs/DESIGN_NOTES.md, gpnet_ros/core/grasp_geometry.py). All rotation distances here
  take the minimum over both twins.
* Zero width (``c1 == c2``) does not define a closing axis: :func:`contacts_to_pose` raises
  ``ValueError`` unless ``axis`` is given; :func:`pose_to_contacts` accepts width 0 (``c1 == c2 == centre``).
* Euler angles: extrinsic ``'xyz'`` (roll about world x, then pitch about world y, then yaw about
  world z), i.e. ``R = Rz(yaw) Ry(pitch) Rx(roll)`` as scipy's ``Rotation.from_euler('xyz', ...)``.
  Roll and yaw lie in ``[-pi, pi]``, pitch in ``[-pi/2, pi/2]``. At gimbal lock roll is set to 0.

Batching
--------
Functions take batches (leading axis ``N``) and also single items (no leading axis); a single
input gives a single output. Pairwise distances take ``(N, ...)`` against ``(M, ...)`` and
return ``(N, M)``; a single item on either side drops that axis (both single: a scalar). Bad
shapes and non-finite values raise ``ValueError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple, Union

import numpy as np
from scipy.spatial.transform import Rotation

ArrayLike = Union[np.ndarray, float, list, tuple]

#: Below this norm the projection of -z_world onto the plane normal to the
#: closing axis is treated as degenerate (closing axis vertical).
DEGENERATE_AXIS_EPS = 1e-6
#: Widths below this (metres) do not define a closing axis.
ZERO_WIDTH_EPS = 1e-12
#: Tolerance on ``R^T R = I`` and ``det R = 1`` for rotation blocks.
ORTHONORMAL_TOL = 1e-6

_WORLD_X = np.array([1.0, 0.0, 0.0])
_WORLD_Z = np.array([0.0, 0.0, 1.0])
# Turning 180 deg about the grasp's own z: right-multiply R by this.
_FLIP = np.diag([-1.0, -1.0, 1.0])


# --------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------
def _as_batch(x: ArrayLike, tail: Tuple[int, ...], name: str) -> Tuple[np.ndarray, bool]:
    """Return ``x`` as a float array of shape ``(N, *tail)`` and whether it was single.

    Raises ``ValueError`` if the shape is neither ``tail`` nor ``(N, *tail)``
    or if any value is not finite.
    """
    arr = np.asarray(x, dtype=float)
    if arr.shape == tail:
        single = True
        arr = arr[None]
    elif arr.ndim == len(tail) + 1 and arr.shape[1:] == tail:
        single = False
    else:
        want = "(" + ", ".join(str(t) for t in tail) + ")" if tail else "()"
        want_b = "(N" + "".join(", " + str(t) for t in tail) + ")"
        raise ValueError(f"{name} must have shape {want} or {want_b}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.unique(np.nonzero(~np.isfinite(arr.reshape(len(arr), -1)))[0])
        raise ValueError(f"{name} has non-finite values at indices {bad.tolist()}")
    return arr, single


def _check_threshold(value: float, name: str) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite non-negative number, got {value}")
    return value


def _pairwise_out(out: np.ndarray, single_a: bool, single_b: bool):
    """Drop the pairwise axes that came from single inputs."""
    if single_a and single_b:
        return out[0, 0].item()
    if single_a:
        return out[0]
    if single_b:
        return out[:, 0]
    return out


def _check_orthonormal(R: np.ndarray, name: str, tol: float = ORTHONORMAL_TOL) -> None:
    """Raise ``ValueError`` unless every ``R[i]`` (N,3,3) is a proper rotation within ``tol``."""
    err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.nonzero((err > tol) | (np.abs(det - 1.0) > tol))[0]
    if bad.size:
        raise ValueError(
            f"{name} is not a proper orthonormal rotation (tol {tol}) at indices {bad.tolist()}"
        )


def normalize(v: ArrayLike) -> np.ndarray:
    """Scale vectors to unit length along the last axis.

    Args:
        v: ``(..., K)`` array, any frame.
    Returns:
        ``(..., K)`` array of unit vectors.
    Raises:
        ValueError: if any vector has (near) zero norm or is not finite.
    """
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        raise ValueError("normalize needs at least a 1-D array")
    if not np.all(np.isfinite(arr)):
        raise ValueError("normalize got non-finite values")
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    small = norm[..., 0] < 1e-12
    if np.any(small):
        idx = np.argwhere(small) if arr.ndim > 1 else np.array([[0]])
        raise ValueError(f"cannot normalize zero-length vectors at indices {idx.tolist()}")
    return arr / norm


# --------------------------------------------------------------------------
# Grasp container
# --------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class GraspPoses:
    """A batch of ``N`` grasps in a parent (object / world) frame.

    Attributes:
        centres: ``(N, 3)`` grasp centres (midpoint of the contacts), metres.
        rotations: ``(N, 3, 3)`` grasp frames, columns ``[x, y, z]`` =
            ``[closing, y, approach]`` in the parent frame.
        widths: ``(N,)`` jaw openings ``|c2 - c1|``, metres, ``>= 0``.

    The arrays are read-only copies. Always batched (``N >= 0``).
    """

    centres: np.ndarray
    rotations: np.ndarray
    widths: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.centres, dtype=float)
        R = np.array(self.rotations, dtype=float)
        if c.size == 0 and R.size == 0:  # allow an empty batch given as []
            c, R = c.reshape(0, 3), R.reshape(0, 3, 3)
        w = np.array(self.widths, dtype=float).reshape(-1)
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"centres must have shape (N, 3), got {c.shape}")
        if R.shape != (len(c), 3, 3):
            raise ValueError(f"rotations must have shape ({len(c)}, 3, 3), got {R.shape}")
        if np.ndim(self.widths) != 1 or w.shape != (len(c),):
            raise ValueError(f"widths must have shape ({len(c)},), got {np.shape(self.widths)}")
        for name, arr in (("centres", c), ("rotations", R), ("widths", w)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"GraspPoses.{name} has non-finite values")
        if np.any(w < 0):
            raise ValueError(f"widths must be >= 0, negative at {np.nonzero(w < 0)[0].tolist()}")
        for name, arr in (("centres", c), ("rotations", R), ("widths", w)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.centres)

    def quats_xyzw(self) -> np.ndarray:
        """``(N, 4)`` orientations as ``(x, y, z, w)`` quaternions, ``w >= 0``."""
        return rotation_to_quat_xyzw(self.rotations).reshape(-1, 4)

    def matrices(self) -> np.ndarray:
        """``(N, 4, 4)`` homogeneous transforms parent <- grasp."""
        return pose_to_matrix(self.centres, self.rotations).reshape(-1, 4, 4)

    def subset(self, idx) -> "GraspPoses":
        """New ``GraspPoses`` with the rows picked by ``idx`` (int, slice, index or bool array)."""
        if np.ndim(idx) == 0 and not isinstance(idx, slice):
            idx = [idx]
        return GraspPoses(self.centres[idx], self.rotations[idx], self.widths[idx])


# --------------------------------------------------------------------------
# Contacts <-> pose
# --------------------------------------------------------------------------
def _phi_zero_approach_unit(a: np.ndarray) -> np.ndarray:
    """phi = 0 approach for unit axes ``a`` (N,3) -> (N,3)."""
    down = -_WORLD_Z
    proj = down - (a @ down)[:, None] * a
    norm = np.linalg.norm(proj, axis=1)
    degenerate = norm < DEGENERATE_AXIS_EPS
    if np.any(degenerate):
        alt = _WORLD_X - (a[degenerate] @ _WORLD_X)[:, None] * a[degenerate]
        proj[degenerate] = alt
        norm[degenerate] = np.linalg.norm(alt, axis=1)
    proj = proj / norm[:, None]
    # Re-project once: for nearly vertical axes the first projection loses
    # orthogonality to ``a`` (cancellation), the second restores it.
    proj = proj - np.einsum("ni,ni->n", proj, a)[:, None] * a
    return proj / np.linalg.norm(proj, axis=1)[:, None]


def phi_zero_approach(axis: ArrayLike) -> np.ndarray:
    """Approach direction for ``phi = 0`` given closing axes.

    The most top-down direction perpendicular to the axis (projection of
    ``-z_world``); for (near) vertical axes, the projection of ``+x_world``.

    Args:
        axis: ``(N, 3)`` or ``(3,)`` closing axes in the parent frame (any
            non-zero length; normalised here).
    Returns:
        ``(N, 3)`` or ``(3,)`` unit approach vectors in the parent frame.
    """
    a, single = _as_batch(axis, (3,), "axis")
    out = _phi_zero_approach_unit(normalize(a))
    return out[0] if single else out


def contacts_to_pose(
    c1: ArrayLike, c2: ArrayLike, phi: ArrayLike, axis: ArrayLike = None
) -> GraspPoses:
    """Grasp poses from the paper's contact parameterisation ``(c1, c2, phi)``.

    Args:
        c1: ``(N, 3)`` or ``(3,)`` first contact points, parent frame, metres.
        c2: same shape as ``c1``; second contact points.
        phi: ``(N,)`` or scalar rotation of the approach about the closing
            axis, radians (a scalar is broadcast to all ``N``).
        axis: optional ``(N, 3)`` or ``(3,)`` closing axes used only where the
            width is zero (``c1 == c2``); normalised here.
    Returns:
        ``GraspPoses`` with ``N`` rows (``N = 1`` for single inputs; it is
        always batched).
    Raises:
        ValueError: on bad shapes / non-finite values, or zero width without
            ``axis`` (the message names the offending indices).
    """
    p1, single1 = _as_batch(c1, (3,), "c1")
    p2, single2 = _as_batch(c2, (3,), "c2")
    if p1.shape != p2.shape:
        raise ValueError(f"c1 and c2 must have the same shape, got {p1.shape} and {p2.shape}")
    n = len(p1)
    ph = np.asarray(phi, dtype=float)
    if ph.ndim == 0:
        ph = np.full(n, float(ph))
    elif ph.shape != (n,) or single1:
        raise ValueError(f"phi must be a scalar or have shape ({n},), got {ph.shape}")
    if not np.all(np.isfinite(ph)):
        raise ValueError(f"phi has non-finite values at indices {np.nonzero(~np.isfinite(ph))[0].tolist()}")

    diff = p2 - p1
    widths = np.linalg.norm(diff, axis=1)
    zero = widths < ZERO_WIDTH_EPS
    a = np.empty_like(diff)
    a[~zero] = diff[~zero] / widths[~zero, None]
    if np.any(zero):
        if axis is None:
            raise ValueError(
                f"zero-width grasps (c1 == c2) at indices {np.nonzero(zero)[0].tolist()} "
                "do not define a closing axis; pass axis=..."
            )
        ax, ax_single = _as_batch(axis, (3,), "axis")
        if ax_single:
            ax = np.repeat(ax, n, axis=0)
        if len(ax) != n:
            raise ValueError(f"axis must have shape (3,) or ({n}, 3), got {np.shape(axis)}")
        a[zero] = normalize(ax[zero])
        widths = np.where(zero, 0.0, widths)

    app0 = _phi_zero_approach_unit(a)
    side = np.cross(a, app0)
    z = np.cos(ph)[:, None] * app0 + np.sin(ph)[:, None] * side
    y = np.cross(z, a)
    R = np.stack([a, y, z], axis=2)
    return GraspPoses(0.5 * (p1 + p2), R, widths)


def pose_to_contacts(
    centres: ArrayLike, rotations: ArrayLike, widths: ArrayLike
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact parameterisation ``(c1, c2, phi)`` of grasp poses.

    ``c1 = centre - width/2 * x``, ``c2 = centre + width/2 * x`` and ``phi`` is
    the angle of the approach ``z`` from ``phi_zero_approach(x)`` about ``x``.

    Args:
        centres: ``(N, 3)`` or ``(3,)`` grasp centres, parent frame, metres.
        rotations: ``(N, 3, 3)`` or ``(3, 3)`` grasp frames (columns x, y, z).
        widths: ``(N,)`` or scalar jaw openings ``>= 0`` (0 gives
            ``c1 == c2 == centre``).
    Returns:
        ``c1`` ``(N, 3)``, ``c2`` ``(N, 3)``, ``phi`` ``(N,)`` in ``(-pi, pi]``
        (or ``(3,)``, ``(3,)``, float for single inputs).
    """
    c, single = _as_batch(centres, (3,), "centres")
    R, single_r = _as_batch(rotations, (3, 3), "rotations")
    w, single_w = _as_batch(widths, (), "widths")
    if not (single == single_r == single_w) or not (len(c) == len(R) == len(w)):
        raise ValueError(
            f"centres, rotations, widths disagree in batch shape: "
            f"{np.shape(centres)}, {np.shape(rotations)}, {np.shape(widths)}"
        )
    if np.any(w < 0):
        raise ValueError(f"widths must be >= 0, negative at {np.nonzero(w < 0)[0].tolist()}")
    x = R[:, :, 0]
    z = R[:, :, 2]
    half = 0.5 * w[:, None] * x
    app0 = _phi_zero_approach_unit(normalize(x))
    side = np.cross(x, app0)
    phi = np.arctan2(np.einsum("ni,ni->n", z, side), np.einsum("ni,ni->n", z, app0))
    phi = np.where(phi <= -np.pi, np.pi, phi)
    c1, c2 = c - half, c + half
    if single:
        return c1[0], c2[0], float(phi[0])
    return c1, c2, phi


# --------------------------------------------------------------------------
# Representations
# --------------------------------------------------------------------------
def rotation_to_quat_xyzw(R: ArrayLike) -> np.ndarray:
    """Rotation matrices to ``(x, y, z, w)`` quaternions with ``w >= 0``.

    Args:
        R: ``(N, 3, 3)`` or ``(3, 3)`` rotation matrices.
    Returns:
        ``(N, 4)`` or ``(4,)`` unit quaternions.
    """
    Rb, single = _as_batch(R, (3, 3), "R")
    if len(Rb) == 0:
        return np.zeros((0, 4))
    q = Rotation.from_matrix(Rb).as_quat()
    q = np.where(q[:, 3:4] < 0, -q, q)
    return q[0] if single else q


def matrix_to_quat(R: ArrayLike) -> tuple[float, float, float, float]:
    """One rotation matrix ``(3, 3)`` to an ``(x, y, z, w)`` quaternion with ``w >= 0``, in plain
    float arithmetic (Shepperd's method: the largest of w, x, y, z is found first, so no
    cancellation). For per-message conversions (tf, poses), where scipy's ``Rotation.from_matrix``
    costs far more per call (docs/DESIGN_NOTES.md, gpnet_ros/core/grasp_geometry.py). ``R`` must
    be a rotation (it is not re-orthogonalised)."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(R, dtype=float)[:3, :3].tolist()
    trace = a + e + i
    if trace > max(a, e, i):
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = ((h - f) / s, (c - g) / s, (d - b) / s, 0.25 * s)
    elif a >= e and a >= i:
        s = 2.0 * math.sqrt(max(1.0 + a - e - i, 0.0))
        q = (0.25 * s, (b + d) / s, (c + g) / s, (h - f) / s)
    elif e >= i:
        s = 2.0 * math.sqrt(max(1.0 - a + e - i, 0.0))
        q = ((b + d) / s, 0.25 * s, (f + h) / s, (c - g) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - a - e + i, 0.0))
        q = ((c + g) / s, (f + h) / s, 0.25 * s, (d - b) / s)
    n = math.sqrt(sum(v * v for v in q))
    sign = -1.0 if q[3] < 0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)


def quat_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """One ``(x, y, z, w)`` quaternion (normalised here) to a ``(3, 3)`` rotation matrix, in plain
    float arithmetic (the per-message counterpart of :func:`quat_xyzw_to_rotation`). ValueError
    for a zero or non-finite quaternion."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion ({x}, {y}, {z}, {w}) has no rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quat_xyzw_to_rotation(q: ArrayLike) -> np.ndarray:
    """``(x, y, z, w)`` quaternions (normalised here) to rotation matrices.

    Args:
        q: ``(N, 4)`` or ``(4,)`` quaternions; zero-norm ones are rejected.
    Returns:
        ``(N, 3, 3)`` or ``(3, 3)`` rotation matrices.
    """
    qb, single = _as_batch(q, (4,), "q")
    if len(qb) == 0:
        return np.zeros((0, 3, 3))
    R = Rotation.from_quat(normalize(qb)).as_matrix()
    return R[0] if single else R


def pose_to_matrix(centres: ArrayLike, rotations: ArrayLike) -> np.ndarray:
    """Homogeneous transforms parent <- grasp.

    Args:
        centres: ``(N, 3)`` or ``(3,)`` translations.
        rotations: ``(N, 3, 3)`` or ``(3, 3)`` rotations.
    Returns:
        ``(N, 4, 4)`` or ``(4, 4)`` matrices ``[[R, c], [0, 1]]``.
    """
    c, single = _as_batch(centres, (3,), "centres")
    R, single_r = _as_batch(rotations, (3, 3), "rotations")
    if single != single_r or len(c) != len(R):
        raise ValueError(
            f"centres {np.shape(centres)} and rotations {np.shape(rotations)} disagree in batch shape"
        )
    T = np.zeros((len(c), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = c
    T[:, 3, 3] = 1.0
    return T[0] if single else T


def matrix_to_pose(T: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """Split homogeneous transforms into centres and rotations.

    Args:
        T: ``(N, 4, 4)`` or ``(4, 4)``; the rotation block must be a proper
            rotation within ``1e-6`` and the last row ``[0, 0, 0, 1]``.
    Returns:
        centres ``(N, 3)`` / ``(3,)`` and rotations ``(N, 3, 3)`` / ``(3, 3)``.
    """
    Tb, single = _as_batch(T, (4, 4), "T")
    bottom_bad = np.nonzero(np.abs(Tb[:, 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > ORTHONORMAL_TOL)[0]
    if bottom_bad.size:
        raise ValueError(f"T last row must be [0, 0, 0, 1]; bad at indices {bottom_bad.tolist()}")
    R = Tb[:, :3, :3].copy()
    _check_orthonormal(R, "T rotation block")
    c = Tb[:, :3, 3].copy()
    if single:
        return c[0], R[0]
    return c, R


def _rotation_to_euler_batch(R: np.ndarray) -> np.ndarray:
    """(N,3,3) -> (N,3) extrinsic xyz angles (roll, pitch, yaw)."""
    cp = np.hypot(R[:, 0, 0], R[:, 1, 0])
    pitch = np.arctan2(-R[:, 2, 0], cp)
    lock = cp < 1e-9
    roll = np.where(lock, 0.0, np.arctan2(R[:, 2, 1], R[:, 2, 2]))
    yaw = np.where(lock, np.arctan2(-R[:, 0, 1], R[:, 1, 1]), np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    return np.stack([roll, pitch, yaw], axis=1)


def rotation_to_euler(R: ArrayLike) -> np.ndarray:
    """Rotation matrices to extrinsic ``'xyz'`` Euler angles ``(roll, pitch, yaw)``.

    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; roll, yaw in ``[-pi, pi]``, pitch in
    ``[-pi/2, pi/2]``; at gimbal lock roll is 0.

    Args:
        R: ``(N, 3, 3)`` or ``(3, 3)``.
    Returns:
        ``(N, 3)`` or ``(3,)`` radians.
    """
    Rb, single = _as_batch(R, (3, 3), "R")
    e = _rotation_to_euler_batch(Rb)
    return e[0] if single else e


def euler_to_rotation(e: ArrayLike) -> np.ndarray:
    """Extrinsic ``'xyz'`` Euler angles ``(roll, pitch, yaw)`` to rotation matrices.

    Args:
        e: ``(N, 3)`` or ``(3,)`` radians.
    Returns:
        ``(N, 3, 3)`` or ``(3, 3)``.
    """
    eb, single = _as_batch(e, (3,), "e")
    if len(eb) == 0:
        return np.zeros((0, 3, 3))
    R = Rotation.from_euler("xyz", eb).as_matrix()
    return R[0] if single else R


def flip_grasp(rotations: ArrayLike) -> np.ndarray:
    """The jaw-symmetric twin: each frame turned 180 deg about its own z.

    Args:
        rotations: ``(N, 3, 3)`` or ``(3, 3)``.
    Returns:
        Same shape, columns ``[-x, -y, z]``.
    """
    R, single = _as_batch(rotations, (3, 3), "rotations")
    out = R @ _FLIP
    return out[0] if single else out


# --------------------------------------------------------------------------
# Pairwise distances
# --------------------------------------------------------------------------
def centre_distance(ca: ArrayLike, cb: ArrayLike):
    """Pairwise Euclidean distances between grasp centres (metres).

    Args:
        ca: ``(N, 3)`` or ``(3,)``; cb: ``(M, 3)`` or ``(3,)``, same frame.
    Returns:
        ``(N, M)`` (single inputs drop their axis; both single: float).
    """
    a, sa = _as_batch(ca, (3,), "ca")
    b, sb = _as_batch(cb, (3,), "cb")
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return _pairwise_out(d, sa, sb)


def rotation_angle(Ra: ArrayLike, Rb: ArrayLike):
    """Pairwise geodesic angle, minimised over the jaw-symmetric twin of ``Rb``.

    ``angle = arccos((trace(Ra^T Rb) - 1) / 2)`` with the trace clipped to
    ``[-1, 3]``; the same for ``Rb`` turned 180 deg about its z; the smaller is
    returned, so a grasp and its flip are at 0 (to ~1e-8 rad, the precision of
    arccos near 1). Values lie in ``[0, pi]``.

    Args:
        Ra: ``(N, 3, 3)`` or ``(3, 3)``; Rb: ``(M, 3, 3)`` or ``(3, 3)``.
    Returns:
        ``(N, M)`` radians (single inputs drop their axis).
    """
    a, sa = _as_batch(Ra, (3, 3), "Ra")
    b, sb = _as_batch(Rb, (3, 3), "Rb")
    # diag_k of Ra^T Rb = sum_i Ra[i,k] Rb[i,k]
    diag = np.einsum("nik,mik->nmk", a, b)
    tr = diag.sum(axis=2)
    tr_flip = -diag[..., 0] - diag[..., 1] + diag[..., 2]
    best = np.clip(np.maximum(tr, tr_flip), -1.0, 3.0)
    ang = np.arccos(np.clip((best - 1.0) / 2.0, -1.0, 1.0))
    return _pairwise_out(ang, sa, sb)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _euler_max_diff_batch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ea = _rotation_to_euler_batch(a)
    out = None
    for twin in (b, b @ _FLIP):
        eb = _rotation_to_euler_batch(twin)
        diff = np.abs(_wrap(ea[:, None, :] - eb[None, :, :])).max(axis=2)
        out = diff if out is None else np.minimum(out, diff)
    return out


def euler_max_difference(Ra: ArrayLike, Rb: ArrayLike):
    """Pairwise ``min over twins of max_k |wrap(theta_a[k] - theta_b[k])|``.

    ``theta`` are extrinsic ``'xyz'`` Euler angles (:func:`rotation_to_euler`),
    each difference wrapped to ``[-pi, pi]``; the minimum is over ``Rb`` and
    its jaw-symmetric twin.

    Args:
        Ra: ``(N, 3, 3)`` or ``(3, 3)``; Rb: ``(M, 3, 3)`` or ``(3, 3)``.
    Returns:
        ``(N, M)`` radians in ``[0, pi]`` (single inputs drop their axis).
    """
    a, sa = _as_batch(Ra, (3, 3), "Ra")
    b, sb = _as_batch(Rb, (3, 3), "Rb")
    return _pairwise_out(_euler_max_diff_batch(a, b), sa, sb)


def rotation_angle_rows(Ra: ArrayLike, Rb: ArrayLike) -> np.ndarray:
    """Row-wise :func:`rotation_angle`: ``Ra[i]`` against ``Rb[i]`` only, ``(N,)`` radians."""
    a, _ = _as_batch(Ra, (3, 3), "Ra")
    b, _ = _as_batch(Rb, (3, 3), "Rb")
    if a.shape != b.shape:
        raise ValueError(f"Ra and Rb must have the same shape, got {a.shape} and {b.shape}")
    diag = np.einsum("nik,nik->nk", a, b)
    best = np.clip(np.maximum(diag.sum(axis=1), -diag[:, 0] - diag[:, 1] + diag[:, 2]), -1.0, 3.0)
    return np.arccos(np.clip((best - 1.0) / 2.0, -1.0, 1.0))


def euler_max_difference_rows(Ra: ArrayLike, Rb: ArrayLike) -> np.ndarray:
    """Row-wise :func:`euler_max_difference`: ``Ra[i]`` against ``Rb[i]`` only, ``(N,)``."""
    a, _ = _as_batch(Ra, (3, 3), "Ra")
    b, _ = _as_batch(Rb, (3, 3), "Rb")
    if a.shape != b.shape:
        raise ValueError(f"Ra and Rb must have the same shape, got {a.shape} and {b.shape}")
    ea = _rotation_to_euler_batch(a)
    return np.minimum(*(np.abs(_wrap(ea - _rotation_to_euler_batch(twin))).max(axis=1) for twin in (b, b @ _FLIP)))


def euler_angle_close(Ra: ArrayLike, Rb: ArrayLike, threshold: float):
    """The paper's rotation test ``||theta_a - theta_b||_inf <= threshold``.

    True where it holds for ``Rb`` or its jaw-symmetric twin (see
    :func:`euler_max_difference`).

    Args:
        Ra: ``(N, 3, 3)`` or ``(3, 3)``; Rb: ``(M, 3, 3)`` or ``(3, 3)``.
        threshold: radians, ``>= 0``.
    Returns:
        bool ``(N, M)`` (single inputs drop their axis).
    """
    thr = _check_threshold(threshold, "threshold")
    d = euler_max_difference(Ra, Rb)
    return np.asarray(d) <= thr if np.ndim(d) else bool(d <= thr)


def grasp_match(
    ca: ArrayLike,
    Ra: ArrayLike,
    cb: ArrayLike,
    Rb: ArrayLike,
    max_distance: float,
    max_angle: float,
    rule: str = "geodesic",
):
    """Pairwise grasp match: centres within ``max_distance`` and rotations within ``max_angle``.

    Args:
        ca: ``(N, 3)`` / ``(3,)`` and Ra: ``(N, 3, 3)`` / ``(3, 3)``, grasps A.
        cb: ``(M, 3)`` / ``(3,)`` and Rb: ``(M, 3, 3)`` / ``(3, 3)``, grasps B.
        max_distance: metres, inclusive.
        max_angle: radians, inclusive.
        rule: ``'geodesic'`` (:func:`rotation_angle`) or ``'euler'``
            (:func:`euler_angle_close`); both respect jaw symmetry.
    Returns:
        bool ``(N, M)`` (single inputs drop their axis).
    """
    dist_thr = _check_threshold(max_distance, "max_distance")
    ang_thr = _check_threshold(max_angle, "max_angle")
    a_c, sa = _as_batch(ca, (3,), "ca")
    a_R, sa_r = _as_batch(Ra, (3, 3), "Ra")
    b_c, sb = _as_batch(cb, (3,), "cb")
    b_R, sb_r = _as_batch(Rb, (3, 3), "Rb")
    if sa != sa_r or len(a_c) != len(a_R):
        raise ValueError(f"ca {np.shape(ca)} and Ra {np.shape(Ra)} disagree in batch shape")
    if sb != sb_r or len(b_c) != len(b_R):
        raise ValueError(f"cb {np.shape(cb)} and Rb {np.shape(Rb)} disagree in batch shape")
    near = centre_distance(a_c, b_c) <= dist_thr
    if rule == "geodesic":
        aligned = rotation_angle(a_R, b_R) <= ang_thr
    elif rule == "euler":
        aligned = _euler_max_diff_batch(a_R, b_R) <= ang_thr
    else:
        raise ValueError(f"rule must be 'geodesic' or 'euler', got {rule!r}")
    return _pairwise_out(near & aligned, sa, sb)


def depth_steps(max_depth: float, step: float) -> np.ndarray:
    """The grasp depths tried, m: ``0, step, 2 step, ... max_depth`` (only 0 when either is 0)."""
    if step <= 0 or max_depth <= 0:
        return np.zeros(1)
    return np.arange(0.0, max_depth + 1e-9, step)


def backed_off(centres: ArrayLike, rotations: ArrayLike, depth: ArrayLike) -> np.ndarray:
    """Grasp centres ``(N, 3)`` moved back along their approach axis (``rotations[:, :, 2]``)
    by ``depth`` (m, a scalar or ``(N,)``): the TCP of a grasp at that depth."""
    R = np.asarray(rotations, dtype=float)
    d = np.asarray(depth, dtype=float)
    return np.asarray(centres, dtype=float) - (d[:, None] if d.ndim else d) * R[:, :, 2]


__all__ = [
    "DEGENERATE_AXIS_EPS",
    "ZERO_WIDTH_EPS",
    "ORTHONORMAL_TOL",
    "GraspPoses",
    "normalize",
    "phi_zero_approach",
    "contacts_to_pose",
    "pose_to_contacts",
    "rotation_to_quat_xyzw",
    "quat_xyzw_to_rotation",
    "pose_to_matrix",
    "matrix_to_pose",
    "rotation_to_euler",
    "euler_to_rotation",
    "flip_grasp",
    "centre_distance",
    "rotation_angle",
    "euler_max_difference",
    "rotation_angle_rows",
    "euler_max_difference_rows",
    "euler_angle_close",
    "grasp_match",
    "depth_steps",
    "backed_off",
]
