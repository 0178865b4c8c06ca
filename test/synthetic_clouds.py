"""Synthetic clouds for demos and tests, made without a renderer."""
from __future__ import annotations

import numpy as np


def box_cloud(size=(0.06, 0.05, 0.10), num_points=2048, seed=0) -> np.ndarray:
    """Points (N, 3) on the top and side faces of a box standing on the table (world frame,
    table z = 0), as a camera above and to the side would see them: the +x, +y and top faces."""
    rng = np.random.default_rng(seed)
    sx, sy, sz = size
    faces = rng.integers(0, 3, num_points)
    u, v = rng.uniform(-0.5, 0.5, num_points), rng.uniform(0.0, 1.0, num_points)
    pts = np.empty((num_points, 3))
    top, px, py = faces == 0, faces == 1, faces == 2
    pts[top] = np.c_[u[top] * sx, (v[top] - 0.5) * sy, np.full(top.sum(), sz)]
    pts[px] = np.c_[np.full(px.sum(), sx / 2), u[px] * sy, v[px] * sz]
    pts[py] = np.c_[u[py] * sx, np.full(py.sum(), sy / 2), v[py] * sz]
    return pts + np.array([0.5, 0.0, 0.0])
