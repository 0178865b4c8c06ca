"""A depth camera over a table-top scene: one object resting on the table, rendered with
PyBullet's TinyRenderer into a scene cloud in the camera's optical frame (table included).

This is what a real depth camera on a robot gives: the segmentation node's input. Frames:
``world`` has the table plane at z = 0; the optical frame is ROS's (+z forward, +x right,
+y down); ``T_world_camera`` maps optical-frame points into the world.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from gpnet_ros.sim.views import CameraIntrinsics, ViewRenderer, backproject, look_at


@dataclass(frozen=True)
class CameraPose:
    """A camera aimed at ``target`` (world) from ``distance`` m at ``elevation_deg`` above the
    table and ``azimuth_deg`` about the world z axis (0: camera on the -x side looking along +x)."""

    distance: float = 0.6
    elevation_deg: float = 50.0
    azimuth_deg: float = 0.0
    target: tuple[float, float, float] = (0.0, 0.0, 0.04)

    def matrix(self) -> np.ndarray:
        """(4,4) T_world_camera of the optical frame."""
        el, az = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        t = np.asarray(self.target, dtype=float)
        eye = t + self.distance * np.array([-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), math.sin(el)])
        return look_at(eye, t)


@dataclass(frozen=True, eq=False)
class SceneCloud:
    """points (N,3) float32 in the optical frame (NaN-free, table included); T_world_camera
    (4,4); object_points_world (M,3): the object's own points (for checks, never planning)."""

    points: np.ndarray
    T_world_camera: np.ndarray
    object_points_world: np.ndarray
    object_name: str
    T_world_object: np.ndarray

    def points_world(self) -> np.ndarray:
        return self.points @ self.T_world_camera[:3, :3].T + self.T_world_camera[:3, 3]


def render_scene(mesh_path: Path, T_world_model: np.ndarray, T_world_object: np.ndarray, object_name: str,
                 camera: CameraPose = CameraPose(), intrinsics: Optional[CameraIntrinsics] = None,
                 depth_noise_std: float = 0.0, num_points: Optional[int] = None, seed: int = 0) -> SceneCloud:
    """Render the table and the object (placed at ``T_world_model``) into a scene cloud.

    ``num_points``: randomly keep that many points (seeded), for clouds of a fixed size."""
    intrinsics = intrinsics or CameraIntrinsics()
    rng = np.random.default_rng(seed)
    T_wc = camera.matrix()
    with ViewRenderer(mesh_path, T_world_model, render_table=True) as renderer:
        depth = renderer.render_depth(T_wc, intrinsics)
    if depth_noise_std > 0:
        depth = depth + rng.normal(0.0, depth_noise_std, depth.shape).astype(np.float32)
    pts, _ = backproject(depth, intrinsics)
    if num_points is not None and len(pts) > num_points:
        pts = pts[np.sort(rng.choice(len(pts), num_points, replace=False))]
    world = pts @ T_wc[:3, :3].T + T_wc[:3, 3]
    obj = world[world[:, 2] > 0.003]
    return SceneCloud(pts.astype(np.float32), T_wc, obj, object_name, np.asarray(T_world_object, dtype=float))


def procedural_scene(category: str = "soda_can", seed: int = 0, camera: CameraPose = CameraPose(),
                     intrinsics: Optional[CameraIntrinsics] = None, depth_noise_std: float = 0.0,
                     num_points: Optional[int] = None) -> SceneCloud:
    """A procedural object of ``category`` (seeded), dropped on the table and at rest, seen by
    ``camera``. Deterministic for fixed arguments."""
    from gpnet_ros.objects.procedural import generate_object
    from gpnet_ros.sim.world import TrialWorld

    with tempfile.TemporaryDirectory() as tmp, TrialWorld() as world:
        model = generate_object(category, seed, Path(tmp))
        stable = world.settle(model, seed)
        return render_scene(model.mesh_path, stable.T_world_model, stable.T_world_object, model.name, camera,
                            intrinsics, depth_noise_std, num_points, seed)
