"""The network's input preprocessing, shared by planning and training: the official code's crop
of the cloud in the run-time object frame, a fixed number of points, and the move from the
dataset's object frame (under the centre of mass) to the run-time frame (under the cloud's
centroid). Both paths take these from here, so training sees what the planner sees."""
from __future__ import annotations

import numpy as np

#: Crop of the official code: |x|, |y| < 0.11 m, 2 mm < z < 0.22 m (object frame).
CROP_HALF_XY, CROP_Z_MIN, CROP_Z_MAX = 0.11, 0.002, 0.22


def crop(points: np.ndarray) -> np.ndarray:
    """The points (N, 3) of the object frame inside the crop box (the table's 2 mm removed)."""
    keep = (np.abs(points[:, 0]) < CROP_HALF_XY) & (np.abs(points[:, 1]) < CROP_HALF_XY) & \
        (points[:, 2] > CROP_Z_MIN) & (points[:, 2] < CROP_Z_MAX)
    return points[keep]


def resample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly ``n`` points: a random subset, or with repeats when the cloud is smaller."""
    return points[rng.choice(len(points), n, replace=len(points) < n)]


def centre_frame(points: np.ndarray) -> np.ndarray:
    """Translation (3,) moving the object frame to the run-time frame: (-cx, -cy, 0)."""
    c = points.mean(axis=0)
    return np.array([-c[0], -c[1], 0.0])
