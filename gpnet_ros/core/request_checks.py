"""Checks of incoming requests (ROS-free): grasp candidates, goal distances, gripper commands,
scene resets. Each function returns "" when the input is fine, else the reason in one sentence,
so that nodes refuse bad requests with a clear answer instead of failing later (or crashing).

Conventions: quaternions (x, y, z, w); metres, newtons. Widths are checked against the stroke
the caller passes (gpnet_ros.gripper.spec.GripperSpec.max_width).
"""
from __future__ import annotations

import math
from typing import Sequence

#: Widths this far above the stroke are still accepted (float rounding of planner output), m.
WIDTH_TOLERANCE = 1e-6
#: A quaternion whose norm is within this of 1 is normalised (rounding, a few typed decimals);
#: farther from 1 it is refused: it is then most likely not a rotation at all (Euler angles, a
#: zero-initialised or scaled orientation), and guessing the intended rotation is not safe.
QUATERNION_NORM_TOLERANCE = 0.01
#: Largest finger force a gripper command may ask for, newtons (the top of ur5_executor's
#: grasp_force range); 0 means the gripper's default.
MAX_FINGER_FORCE = 200.0


def _finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def _fmt(values: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(v):.6g}" for v in values) + ")"


def quaternion_problem(q: Sequence[float], tolerance: float = QUATERNION_NORM_TOLERANCE) -> str:
    """Why the quaternion (x, y, z, w) is not a rotation, or "" (norm within ``tolerance`` of 1)."""
    if len(q) != 4 or not _finite(q):
        return f"orientation {_fmt(q)} is not 4 finite numbers"
    norm = math.sqrt(sum(float(v) ** 2 for v in q))
    if norm < 1e-9:
        return "orientation is the zero quaternion (not a rotation)"
    if abs(norm - 1.0) > tolerance:
        return f"orientation quaternion has norm {norm:.4g}, not 1 (tolerance {tolerance:g})"
    return ""


def pose_problem(position: Sequence[float], quaternion: Sequence[float]) -> str:
    """Why a pose (position (3,), quaternion (x, y, z, w)) is unusable, or ""."""
    if len(position) != 3 or not _finite(position):
        return f"position {_fmt(position)} is not 3 finite numbers"
    return quaternion_problem(quaternion)


def width_problem(width: float, max_width: float) -> str:
    """Why a grasp width (m) lies outside the gripper's stroke [0, max_width], or ""."""
    if not math.isfinite(float(width)):
        return f"width {width} is not a finite number"
    if width < 0 or width > max_width + WIDTH_TOLERANCE:
        return f"width {width:.4g} m is outside the gripper stroke [0, {max_width:g}] m"
    return ""


def grasp_candidate_problem(position: Sequence[float], quaternion: Sequence[float], width: float,
                            max_width: float) -> str:
    """Why one grasp candidate cannot be executed as given (pose, then width), or ""."""
    return pose_problem(position, quaternion) or width_problem(width, max_width)


def distance_problem(name: str, value: float, high: float) -> str:
    """Why a goal distance (m; 0 = the node's default) is not in [0, high], or ""."""
    if not math.isfinite(float(value)):
        return f"{name} {value} is not a finite number"
    if not 0.0 <= value <= high:
        return f"{name} {value:.4g} m is outside [0, {high:g}] m (0 = the default)"
    return ""


def gripper_command_problem(width: float, force: float, max_width: float,
                            max_force: float = MAX_FINGER_FORCE) -> str:
    """Why a gripper command (width m, < 0 = only report; force N per finger, 0 = default) is
    refused, or ""."""
    if not math.isfinite(float(width)):
        return f"width {width} is not a finite number (a negative width only reports)"
    if width > max_width + WIDTH_TOLERANCE:
        return f"width {width:.4g} m is beyond the gripper stroke {max_width:g} m"
    if not math.isfinite(float(force)) or not 0.0 <= force <= max_force:
        return f"force {force} N is outside [0, {max_force:g}] N (0 = the default)"
    return ""


def seed_problem(name: str, seed: int) -> str:
    """Why a seed is refused (numpy generators take non-negative seeds only), or ""."""
    return f"{name} must be >= 0, got {seed}" if int(seed) < 0 else ""


#: Upper bounds of an execute_grasp goal's distances, metres (the UR5 reaches about 0.85 m).
MAX_LIFT_HEIGHT = 1.0
MAX_PRE_GRASP_DISTANCE = 0.5


def execute_goal_problem(num_candidates: int, lift_height: float, pre_grasp_distance: float) -> str:
    """Why an execute_grasp goal is refused as a whole (no candidates, a bad distance), or ""."""
    if num_candidates == 0:
        return "the goal has no candidate grasps"
    return (distance_problem("lift_height", lift_height, MAX_LIFT_HEIGHT)
            or distance_problem("pre_grasp_distance", pre_grasp_distance, MAX_PRE_GRASP_DISTANCE))
