"""True grasp widths on a mesh (gpnet_ros.eval.width_error)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from gpnet_ros.eval.width_error import surface_samples, true_widths, width_errors


def _grasp(centre, R=None) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.eye(3) if R is None else R, centre
    return T


def test_widths_are_where_the_closing_pads_stop():
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    surface = surface_samples(box, seed=1)
    across_x = _grasp((0.0, 0.0, 0.03))                                       # closes along x: 40 mm
    across_y = _grasp((0.0, 0.0, 0.0), Rotation.from_euler("z", 90, degrees=True).as_matrix())   # 60 mm
    tilted = _grasp((0.0, 0.0, 0.0), Rotation.from_euler("y", 30, degrees=True).as_matrix())
    beside = _grasp((0.0, 0.09, 0.0))                                         # pads sweep nothing
    w = true_widths(surface, np.stack([across_x, across_y, tilted, beside]))
    assert w[0] == pytest.approx(0.04, abs=0.001) and w[1] == pytest.approx(0.06, abs=0.001)
    # tilted 30 deg about y: the closing line crosses the 40 mm box on a slant, the pads stop at
    # the box's side faces, farther apart than 40 mm
    assert 0.04 / np.cos(np.radians(30)) - 0.002 < w[2] < 0.085 and np.isnan(w[3])
    e = width_errors([0.05, 0.055, 0.085, 0.05], w)
    assert e.misses == 1 and len(e.errors) == 3 and e.errors[0] == pytest.approx(0.01, abs=0.001)
    s = e.summary()
    assert s["grasps"] == 3 and s["under_0mm"] == pytest.approx(1 / 3) and s["mae_mm"] > 0
