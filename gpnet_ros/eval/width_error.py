"""How far a grasp's width is from the object's width at its contacts.

The true width of a grasp is measured on the object's mesh: the surface points inside the box
the two pads sweep while they close (grasp frame: |x| <= max_width / 2, |y| <= pad_width / 2,
|z| <= pad_length / 2), and the width is the spread of those points along the closing axis x,
max x - min x: where the closing pads stop. A grasp whose pads sweep no surface has no true
width (NaN; counted as a miss). The surface is sampled evenly (seeded), at about 1 point per
mm^2 by default.

Frames: grasps and the mesh in one frame (the model frame, metres).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from gpnet_ros.gripper.spec import GripperSpec


def surface_samples(mesh: trimesh.Trimesh, per_m2: float = 1e6, seed: int = 0) -> np.ndarray:
    """(K, 3) points spread over ``mesh``'s surface, ``per_m2`` per square metre (seeded)."""
    count = int(np.clip(mesh.area * per_m2, 1000, 400_000))
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points, dtype=float)


def true_widths(surface: np.ndarray, T_grasps: np.ndarray, gripper: GripperSpec | None = None) -> np.ndarray:
    """(N,) widths at the contacts of the grasps ``T_grasps`` (N, 4, 4) on an object whose
    surface points are ``surface`` (K, 3), same frame; NaN where the pads sweep none."""
    T = np.asarray(T_grasps, dtype=float).reshape(-1, 4, 4)
    gripper = gripper or GripperSpec()
    half = np.array([gripper.max_width / 2, gripper.pad_width / 2, gripper.pad_length / 2])
    out = np.full(len(T), np.nan)
    for i, G in enumerate(T):
        local = (surface - G[:3, 3]) @ G[:3, :3]            # grasp frame
        x = local[np.all(np.abs(local) <= half, axis=1), 0]
        if len(x) >= 2:
            out[i] = float(x.max() - x.min())
    return out


@dataclass(frozen=True)
class WidthErrors:
    """Predicted minus true widths (m) of the grasps whose pads touch the object, and how many
    did not."""

    errors: np.ndarray
    misses: int

    def summary(self) -> dict:
        e = self.errors
        if len(e) == 0:
            return {"grasps": 0, "misses": self.misses}
        return {"grasps": int(len(e)), "misses": self.misses, "mean_mm": float(e.mean() * 1e3),
                "median_mm": float(np.median(e) * 1e3), "mae_mm": float(np.abs(e).mean() * 1e3),
                "p90_abs_mm": float(np.percentile(np.abs(e), 90) * 1e3),
                "over_10mm": float(np.mean(e > 0.010)), "under_0mm": float(np.mean(e < 0.0))}


def width_errors(predicted, true) -> WidthErrors:
    """Errors of the grasps whose true width is known."""
    predicted, true = np.asarray(predicted, float), np.asarray(true, float)
    hit = np.isfinite(true)
    return WidthErrors(predicted[hit] - true[hit], int((~hit).sum()))
