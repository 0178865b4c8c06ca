"""A seeded, repeatable RANSAC plane fit (numpy).

Open3D 0.20's ``PointCloud.segment_plane`` is not repeatable: with ``o3d.utility.random.seed``
set to the same value before every call, the same cloud gets planes that differ by about 1e-5
from one call to the next in a long process (even with OMP_NUM_THREADS=1;
docs/DESIGN_NOTES.md, Repeatable segmentation). A plane that moves by 1e-5 moves every object
frame and so every grasp, and a clutter run did not repeat. This fit draws its samples from
numpy's generator, seeded per call, and gives the same plane for the same points every time.

Units are the points' (metres); planes are ``(a, b, c, d)`` with ``a x + b y + c z + d = 0`` and a
unit normal ``(a, b, c)``.
"""
from __future__ import annotations

import numpy as np

_CHUNK = 64          # hypotheses scored at once
SCORE_POINTS = 4096  # hypotheses are scored on at most this many of the points, drawn at random


def ransac_plane(points: np.ndarray, distance: float, iterations: int, seed: int = 0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The plane with the most points within ``distance`` among ``iterations`` planes through
    three points drawn at random (the first such plane on ties), refitted by least squares to
    its inliers. ``points`` (N, 3), N >= 3. Returns (plane (4,), inlier indices (K,) sorted) of
    the refitted plane; with no non-degenerate sample, the least-squares plane of all points.

    The hypotheses are counted on :data:`SCORE_POINTS` of the points (all of them when fewer):
    a plane that holds a fraction f of the cloud holds about f of a random subset, and the
    refit and the inliers use every point. On a 40,000-point table scene (2-core machine) that
    took 24 ms against 270 ms counting on all points, and Open3D's threaded fit 18-20 ms."""
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise ValueError(f"need (N >= 3, 3) points, got {P.shape}")
    rng = np.random.default_rng(seed)
    samples = rng.integers(0, len(P), size=(max(int(iterations), 1), 3))
    S = P if len(P) <= SCORE_POINTS else P[rng.choice(len(P), SCORE_POINTS, replace=False)]
    best_count, best = -1, None
    for s in range(0, len(samples), _CHUNK):
        a, b, c = (P[samples[s:s + _CHUNK, k]] for k in range(3))
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 1e-12
        if not ok.any():
            continue
        n, a = n[ok] / norm[ok, None], a[ok]
        d = -np.einsum("ij,ij->i", n, a)
        counts = (np.abs(S @ n.T + d) <= distance).sum(axis=0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), np.append(n[k], d[k])
    inliers = (np.arange(len(P)) if best is None
               else np.nonzero(np.abs(P @ best[:3] + best[3]) <= distance)[0])
    plane = fit_plane(P[inliers]) if len(inliers) >= 3 else best
    return plane, np.nonzero(np.abs(P @ plane[:3] + plane[3]) <= distance)[0]


def fit_plane(points: np.ndarray) -> np.ndarray:
    """Least-squares plane (4,) of ``points`` (N >= 3, 3): through their centroid, normal along
    the direction of least spread (the 3 x 3 scatter matrix's smallest eigenvector: no
    threaded LAPACK call on the N points)."""
    centre = points.mean(axis=0)
    q = points - centre
    normal = np.linalg.eigh(q.T @ q)[1][:, 0]
    return np.append(normal, -normal @ centre)
