"""UR5 (CB3) kinematics from the standard DH parameters; analytic IK via ``ur_analytic_ik``.

Frames: ``base`` is the DH base frame of the arm (z up along joint 1; it differs from the
ROS ``ur_description`` ``base_link`` by 180 degrees about z); ``tool0`` is the flange frame
(z out of the flange). The gripper TCP sits ``tcp_offset`` along tool0's z (Robotiq 2F-85 on
the flange: 0.14 m, see gpnet_ros.gripper.spec.GripperSpec.tcp_depth). Grasp poses follow
docs/ARCHITECTURE.md: TCP +z = approach, +x = closing axis, so T_base_tcp = T_base_tool0 @ Tz(tcp_offset).
Joint order: shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3 (radians).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
# standard DH (d, a, alpha) per joint, metres / radians (Universal Robots' published UR5 values)
DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
#: Capsule radius of each arm link (shoulder ... wrist_3), metres: the simulated arm's collision
#: shapes and the executor's table-clearance check use the same values.
LINK_RADII = (0.06, 0.054, 0.045, 0.04, 0.04, 0.035)


@dataclass(frozen=True)
class JointLimits:
    """Position (rad), velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) limits per
    joint. Velocity: the UR5's 180 deg/s; acceleration and jerk: conservative values for smooth,
    trackable simulated motion (parameters of the executor)."""

    lower: tuple = (-2 * np.pi,) * 6
    upper: tuple = (2 * np.pi,) * 6
    velocity: tuple = (np.pi,) * 6
    acceleration: tuple = (3.0,) * 6
    jerk: tuple = (15.0,) * 6

    def within(self, q: np.ndarray, margin: float = 1e-6) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= np.asarray(self.lower) - margin) and np.all(q <= np.asarray(self.upper) + margin))

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0, jerk: float = 1.0) -> "JointLimits":
        return JointLimits(self.lower, self.upper, tuple(v * velocity for v in self.velocity),
                           tuple(a * acceleration for a in self.acceleration), tuple(j * jerk for j in self.jerk))


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Rz(theta) Tz(d) Tx(a) Rx(alpha), (4,4)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def forward_kinematics(q: np.ndarray, all_frames: bool = False):
    """T_base_tool0 (4,4) for joints ``q`` (6,); with ``all_frames`` the 7 frames base..tool0."""
    T = np.eye(4)
    frames = [T]
    for i in range(6):
        T = T @ dh_transform(float(q[i]), DH_D[i], DH_A[i], DH_ALPHA[i])
        frames.append(T)
    return frames if all_frames else T


def tcp_transform(tcp_offset: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = tcp_offset
    return T


def inverse_kinematics(T_base_tool0: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """All analytic IK solutions (K,6), K <= 8, each checked against :func:`forward_kinematics`
    (solutions off by more than ``tol`` m or rad are dropped; near singularities some are)."""
    import ur_analytic_ik

    T = np.asarray(T_base_tool0, dtype=float)
    sols = ur_analytic_ik.ur5.inverse_kinematics(T)
    out = []
    for q in sols:
        q = np.asarray(q, dtype=float)
        if not np.all(np.isfinite(q)):
            continue
        F = forward_kinematics(q)
        if np.abs(F[:3, 3] - T[:3, 3]).max() < tol * 10 and np.abs(F[:3, :3] - T[:3, :3]).max() < tol * 100:
            out.append(q)
    return np.array(out).reshape(-1, 6)


def equivalent_configurations(q: np.ndarray, limits: JointLimits) -> np.ndarray:
    """Every q + 2 pi k (per joint) within the limits, (M,6): the same pose, other windings."""
    options = []
    for j in range(6):
        cands = [q[j] + 2 * np.pi * k for k in (-2, -1, 0, 1, 2)]
        options.append([c for c in cands if limits.lower[j] - 1e-9 <= c <= limits.upper[j] + 1e-9])
    if any(not o for o in options):
        return np.zeros((0, 6))
    grids = np.meshgrid(*options, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def ik_nearest(T_base_tool0: np.ndarray, q_current: np.ndarray, limits: JointLimits = JointLimits(),
               accept=None) -> np.ndarray | None:
    """The IK solution (over all branches and windings within ``limits``) nearest ``q_current``
    (max joint distance, then sum) that ``accept(q)`` (e.g. a collision check) allows; None if none."""
    cands = [c for q in inverse_kinematics(T_base_tool0) for c in equivalent_configurations(q, limits)]
    if not cands:
        return None
    cands = np.array(cands)
    diff = np.abs(cands - np.asarray(q_current)[None])
    order = np.lexsort((diff.sum(1), diff.max(1)))
    for i in order:
        if accept is None or accept(cands[i]):
            return cands[i]
    return None
