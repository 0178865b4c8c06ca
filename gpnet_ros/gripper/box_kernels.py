"""Compiled loops of the gripper checks (numba): per grasp, the cloud points inside the gripper's
boxes and the box sample points inside the height-map solid, each stopping at the first point
that settles the answer.

The vectorised form tests every point against every grasp (G x M comparisons, most of the checks'
time), though a grasp is refused once ``limit + 1`` points are inside it, and most grasps that
the checks see are refused (``gpnet bench planners``, docs/PLANNERS.md). Here each grasp stops
there. Arithmetic is float64 throughout (the vectorised form was float32: a point within about
1e-7 m of a box face may count differently).

Frames: object frame in, grasp frame (origin between the pads, +x closing axis, +z approach)
inside; metres. The box model is GripperChecks.cloud_counts' and clear_of_heightmap's.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def box_hits(P, centres, R, half_open, reach, finger, palm, margin, limit, support, sweep):  # pragma: no cover
    """Per grasp g: (hits, count), int64 (G,) each.

    P (M, 3) points; centres (G, 3); R (G, 3, 3) grasp rotations (columns: grasp axes in the
    object frame); half_open (G,) half the jaw opening; reach (G,) half-width of the closing
    region along x. finger = (pad half-width, pad half-length, finger depth along x, palm
    offset); palm = (half x, half y, tcp depth). A point is a hit inside either finger box
    (|y| <= pw + m, half_open - m <= |x| <= half_open + depth + m, -palm_offset - m <= z <= pl + m)
    or the palm box (-tcp_depth - m <= z <= -palm_offset + m, |x| <= px + m, |y| <= py + m),
    both reaching ``sweep`` further back along -z (the gripper's path from a pre-grasp ``sweep``
    back along its approach: a finger from -palm_offset - sweep, the palm from -tcp_depth - sweep);
    it counts for support when |x| <= reach, |y| <= pw, |z| <= pl. ``limit``: a grasp stops at
    ``limit + 1`` hits (its hits then read ``limit + 1``, its count what was seen so far);
    a negative limit never stops. ``support`` False: counts stay 0."""
    pw, pl, depth, po = finger[0], finger[1], finger[2], finger[3]
    px, py, tcp = palm[0], palm[1], palm[2]
    G, M = centres.shape[0], P.shape[0]
    hits = np.zeros(G, dtype=np.int64)
    counts = np.zeros(G, dtype=np.int64)
    for g in range(G):
        cx, cy, cz = centres[g, 0], centres[g, 1], centres[g, 2]
        h, r = half_open[g], reach[g]
        n_hit, n_sup = 0, 0
        for k in range(M):
            dx, dy, dz = P[k, 0] - cx, P[k, 1] - cy, P[k, 2] - cz
            ay = abs(dx * R[g, 0, 1] + dy * R[g, 1, 1] + dz * R[g, 2, 1])
            if ay > py + margin and ay > pw + margin:
                continue
            z = dx * R[g, 0, 2] + dy * R[g, 1, 2] + dz * R[g, 2, 2]
            if z > pl + margin or z < -tcp - sweep - margin:
                continue
            ax = abs(dx * R[g, 0, 0] + dy * R[g, 1, 0] + dz * R[g, 2, 0])
            in_finger = (ay <= pw + margin and ax >= h - margin and ax <= h + depth + margin
                         and z >= -po - sweep - margin)
            in_palm = z <= -po + margin and ax <= px + margin and ay <= py + margin
            if in_finger or in_palm:
                n_hit += 1
                if 0 <= limit < n_hit:
                    break
            if support and ax <= r and ay <= pw and abs(z) <= pl:
                n_sup += 1
        hits[g], counts[g] = n_hit, n_sup
    return hits, counts


@njit(cache=True, nogil=True)
def any_in_solid(centres, R, half_open, local, side, origin, cell, heights, tolerance):  # pragma: no cover
    """bool (G,): some sample point of grasp g's gripper boxes lies inside the height-map solid.

    local (K, 3) grasp-frame sample points, each moved ``side[k] * half_open[g]`` along x;
    origin (2,), cell, heights (nx, ny): HeightMap's grid (``-inf`` where empty; indices clipped
    onto the grid, whose outer ring is empty). Inside: above ``-tolerance`` and more than
    ``tolerance`` below its column's height (HeightMap.solid)."""
    G, K = centres.shape[0], local.shape[0]
    nx, ny = heights.shape
    out = np.zeros(G, dtype=np.bool_)
    for g in range(G):
        for k in range(K):
            lx = local[k, 0] + side[k] * half_open[g]
            ly, lz = local[k, 1], local[k, 2]
            wz = centres[g, 2] + R[g, 2, 0] * lx + R[g, 2, 1] * ly + R[g, 2, 2] * lz
            if wz <= -tolerance:
                continue
            wx = centres[g, 0] + R[g, 0, 0] * lx + R[g, 0, 1] * ly + R[g, 0, 2] * lz
            wy = centres[g, 1] + R[g, 1, 0] * lx + R[g, 1, 1] * ly + R[g, 1, 2] * lz
            ix = min(max(np.floor((wx - origin[0]) / cell), 0.0), nx - 1.0)
            iy = min(max(np.floor((wy - origin[1]) / cell), 0.0), ny - 1.0)
            if wz < heights[int(ix), int(iy)] - tolerance:
                out[g] = True
                break
    return out
