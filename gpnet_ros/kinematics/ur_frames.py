"""The UR5's frames as ur_description names them (REP 103/105), from the joint positions.

ur_description's UR5 chain (its default_kinematics.yaml and ur_macro.xacro):
  base_link -> base_link_inertia (Rz(pi)) -> shoulder_link -> upper_arm_link -> forearm_link
  -> wrist_1_link -> wrist_2_link -> wrist_3_link -> flange -> tool0,
  base_link -> base (Rz(pi)): ``base`` is the frame of the robot controller (the DH base).
Each revolute joint turns its child about the child's z. ``base`` and ``tool0`` are exactly
gpnet_ros.kinematics.ur5's DH base and flange frames (test/test_ur_frames.py), so the DH
convention stays inside kinematics: T_base_tool0 = forward_kinematics(q).
Quaternions are never used here: (4,4) homogeneous matrices, metres.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gpnet_ros.kinematics.ur5 import JOINT_NAMES

BASE_LINK, BASE, TOOL0 = "base_link", "base", "tool0"


def origin(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A URDF <origin>: translation ``xyz`` and fixed-axis roll, pitch, yaw, (4,4)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    return T


_PI = np.pi
# (parent, child, joint origin) of the six revolute joints, in JOINT_NAMES order (UR5 nominal
# kinematics as ur_description ships it)
ARM_JOINTS = (
    ("base_link_inertia", "shoulder_link", origin((0, 0, 0.089159))),
    ("shoulder_link", "upper_arm_link", origin(rpy=(_PI / 2, 0, 0))),
    ("upper_arm_link", "forearm_link", origin((-0.425, 0, 0))),
    ("forearm_link", "wrist_1_link", origin((-0.39225, 0, 0.10915))),
    ("wrist_1_link", "wrist_2_link", origin((0, -0.09465, 0), (_PI / 2, 0, 0))),
    ("wrist_2_link", "wrist_3_link", origin((0, 0.0823, 0), (_PI / 2, _PI, _PI))),
)
#: (parent, child, T_parent_child) of the fixed joints
FIXED_JOINTS = (
    (BASE_LINK, "base_link_inertia", origin(rpy=(0, 0, _PI))),
    (BASE_LINK, BASE, origin(rpy=(0, 0, _PI))),
    ("wrist_3_link", "flange", origin(rpy=(0, -_PI / 2, -_PI / 2))),
    ("flange", TOOL0, origin(rpy=(_PI / 2, 0, _PI / 2))),
)
#: T_base_link_base: ur_description's base_link is the DH base turned 180 degrees about z
T_BASE_LINK_BASE = FIXED_JOINTS[1][2]


def _rz(theta: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(theta), np.sin(theta)
    T[:2, :2] = ((c, -s), (s, c))
    return T


def joint_transforms(q) -> list[tuple[str, str, np.ndarray]]:
    """(parent, child, T_parent_child) of the six arm joints at positions ``q`` (6,), radians,
    in JOINT_NAMES order: what /tf carries while the arm moves."""
    if len(q) != len(JOINT_NAMES):
        raise ValueError(f"need {len(JOINT_NAMES)} joint positions, got {len(q)}")
    return [(parent, child, T @ _rz(float(qi))) for (parent, child, T), qi in zip(ARM_JOINTS, q, strict=True)]


def chain(q) -> dict[str, np.ndarray]:
    """T_base_link_frame for every frame of the arm at joints ``q`` (6,)."""
    out = {BASE_LINK: np.eye(4)}
    for parent, child, T in [*FIXED_JOINTS[:2], *joint_transforms(q), *FIXED_JOINTS[2:]]:
        out[child] = out[parent] @ T
    return out
