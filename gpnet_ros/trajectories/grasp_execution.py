"""Executing one ranked list of grasps with the UR5 (ROS-free): motion planning per candidate,
then the phases home -> pre-grasp -> grasp (along the approach axis) -> close -> lift -> return
to the start joints. Every motion is a Ruckig trajectory (gpnet_ros.trajectories.ruckig_motion);
the approach and the lift follow straight TCP lines (IK every centimetre, ``straight_lines``): a
lift interpolated in joint space swings the TCP sideways on its way up, dragging the object
against its neighbours in clutter (docs/DESIGN_NOTES.md, Clutter failures after that).

The robot is anything with the :class:`Robot` interface (the PyBullet cell in-process, or the
sim_robot node behind the ur5_executor node). Poses are TCP poses in the arm's ``base`` frame
(docs/ARCHITECTURE.md grasp frame: +z approach, +x closing axis).
"""
from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from gpnet_ros.core.cell_defaults import LIFT_HEIGHT, PRE_GRASP_DISTANCE
from gpnet_ros.core.request_checks import width_problem
from gpnet_ros.gripper.checks import open_gripper_bounds
from gpnet_ros.gripper.spec import GripperSpec
from gpnet_ros.kinematics.ur5 import LINK_RADII, JointLimits, forward_kinematics, ik_nearest, tcp_transform
from gpnet_ros.trajectories.ruckig_motion import MotionError, SampledTrajectory, plan_motion, plan_path

#: How an ExecutionResult's reason starts when the fingers closed on nothing before the lift.
MISSED = "gripper closed to"


class Phase(enum.IntEnum):
    """Feedback phases (values match gpnet_msgs/action/ExecuteGrasp feedback constants)."""

    PLANNING = 0
    APPROACH = 1
    GRASP = 2
    CLOSE = 3
    LIFT = 4
    RETURN = 5
    DONE = 6


class Robot(Protocol):
    def joint_positions(self) -> np.ndarray: ...

    def follow(self, trajectory: SampledTrajectory, should_stop: Callable[[], bool] | None = None
               ) -> tuple[int, float]:
        """Track the trajectory; when ``should_stop()`` turns true, brake smoothly (Ruckig stop)
        and return early. Returns (samples executed, max tracking error, rad)."""

    def set_gripper(self, width: float, force: float | None = None) -> float: ...

    def holding(self) -> bool: ...


@dataclass(frozen=True)
class ExecutionConfig:
    """pre_grasp_distance: back-off along the approach axis, m; lift_height: TCP rise, m;
    approach_speed / lift_speed: fractions of the joint limits for the slow moves;
    table_z: table height in the base frame, m; table_clearance: how far every arm link and the
    open gripper must stay above it, m; max_tracking_error: rad before a motion is called failed;
    open_margin: None opens the gripper to the full stroke before the approach, a number to the
    grasp's width plus that margin (in clutter, fingers opened less wide touch fewer neighbours).
    straight_lines: the approach and the lift follow straight TCP lines (IK at every
    ``line_step`` m); False, or where a line has no IK all along, they are joint-space moves.
    Speeds are fractions of the joint limits (velocity, acceleration and jerk alike)."""

    pre_grasp_distance: float = PRE_GRASP_DISTANCE
    lift_height: float = LIFT_HEIGHT   # the protocol's TCP lift (gpnet_ros.core.cell_defaults)
    approach_speed: float = 0.25
    lift_speed: float = 0.5
    return_speed: float = 0.5        # carrying the object back: slower than free motions
    table_z: float = 0.0
    table_clearance: float = 0.0     # the open-gripper points are the pads' outer corners at full
                                     # stroke, a box around the fingers; a margin leaves grasps low
                                     # on lying objects without a plan (docs/DESIGN_NOTES.md)
    max_tracking_error: float = 0.15  # rad; contact in the final approach deflects the arm (docs/DESIGN_NOTES.md)
    max_line_deviation: float = 0.01
    grasp_force: float = 40.0
    open_margin: float | None = None   # None: open to the full stroke before the approach; else to the
                                       # planned width plus this margin (m), at most the stroke
    return_to_start: bool = True
    straight_lines: bool = True
    line_step: float = 0.01
    limits: JointLimits = JointLimits()
    gripper: GripperSpec = GripperSpec()
    period: float = 1.0 / 120.0


@dataclass
class GraspPlan:
    index: int
    q_pre: np.ndarray
    q_grasp: np.ndarray
    q_lift: np.ndarray
    width: float
    approach_path: np.ndarray | None = None   # (K, 6) joints along the straight approach, q_pre .. q_grasp
    lift_path: np.ndarray | None = None       # (K, 6) along the straight lift, q_grasp .. q_lift


@dataclass
class ExecutionResult:
    success: bool = False
    grasp_index: int = -1
    reason: str = ""
    lift_height_reached: float = 0.0
    object_held: bool = False
    skipped: list = field(default_factory=list)       # (index, reason)
    phase_times: dict = field(default_factory=dict)   # phase name -> seconds (robot time)
    cancelled: bool = False


class GraspExecutor:
    def __init__(self, robot: Robot, config: ExecutionConfig = ExecutionConfig(),
                 feedback: Callable[[Phase, int, float], None] | None = None) -> None:
        self.robot = robot
        self.config = config
        self._feedback = feedback or (lambda phase, index, progress: None)
        self._gripper_pts = open_gripper_bounds(config.gripper)
        self._T_tool0_tcp = tcp_transform(config.gripper.tcp_depth)
        self._cancel = False
        self._commanded: np.ndarray | None = None

    # -- checks -------------------------------------------------------------------------------
    def clear_of_table(self, q: np.ndarray) -> bool:
        """Every link capsule from the upper arm on, and the open gripper, above the table."""
        frames = forward_kinematics(q, all_frames=True)
        lim = self.config.table_z + self.config.table_clearance
        for i in range(1, 6):  # link i+1 spans frame i -> frame i+1 (upper arm .. wrist 3)
            for F in (frames[i], frames[i + 1]):
                if F[2, 3] - LINK_RADII[i] < lim:
                    return False
        T = frames[6] @ self._T_tool0_tcp
        world = self._gripper_pts @ T[:3, :3].T + T[:3, 3]
        return bool(world[:, 2].min() >= lim)

    def _line_ok(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        """The joint-space move qa -> qb keeps the TCP near the straight line between its ends."""
        Ta = forward_kinematics(qa) @ self._T_tool0_tcp
        Tb = forward_kinematics(qb) @ self._T_tool0_tcp
        a, b = Ta[:3, 3], Tb[:3, 3]
        ab = b - a
        for s in np.linspace(0, 1, 11)[1:-1]:
            x = (forward_kinematics(qa + s * (qb - qa)) @ self._T_tool0_tcp)[:3, 3]
            t = np.clip((x - a) @ ab / max(ab @ ab, 1e-12), 0, 1)
            if np.linalg.norm(x - (a + t * ab)) > self.config.max_line_deviation:
                return False
        return True

    def line_path(self, q_from: np.ndarray, T_from: np.ndarray, T_to: np.ndarray) -> np.ndarray | None:
        """Joints (K, 6) that keep the TCP on the straight line T_from -> T_to (TCP poses in
        the base frame, the orientation of T_to throughout), IK every ``line_step`` m from
        ``q_from`` on the nearest branch, within the limits and clear of the table; None where a
        step has no such solution or jumps (over 0.3 rad: a wrist flip)."""
        cfg = self.config
        a, b = T_from[:3, 3], T_to[:3, 3]
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / cfg.line_step)))
        inv = np.linalg.inv(self._T_tool0_tcp)
        qs = [np.asarray(q_from, dtype=float)]
        for t in np.linspace(0.0, 1.0, k + 1)[1:]:
            T = T_to.copy()
            T[:3, 3] = a + t * (b - a)
            q = ik_nearest(T @ inv, qs[-1], cfg.limits, self.clear_of_table)
            if q is None or np.abs(q - qs[-1]).max() > 0.3:
                return None
            qs.append(q)
        return np.array(qs)

    def plan_grasp(self, index: int, T_base_grasp: np.ndarray, width: float, q_start: np.ndarray
                   ) -> tuple[GraspPlan | None, str]:
        """IK for pre-grasp, grasp and lift (nearest branches, within limits, clear of the table)
        and the approach-line check; (plan, "") or (None, reason)."""
        cfg = self.config
        T = np.asarray(T_base_grasp, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            return None, "grasp pose is not a finite 4x4 transform"
        if not np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-4) or np.linalg.det(T[:3, :3]) < 0:
            return None, "grasp pose rotation is not a proper rotation matrix"
        if why := width_problem(width, cfg.gripper.max_width):
            return None, why
        back = np.eye(4)
        back[2, 3] = -cfg.pre_grasp_distance
        T_pre = T @ back
        T_lift = T.copy()
        T_lift[2, 3] += cfg.lift_height
        inv = np.linalg.inv(self._T_tool0_tcp)
        q_pre = ik_nearest(T_pre @ inv, q_start, cfg.limits, self.clear_of_table)
        if q_pre is None:
            return None, "no IK solution for the pre-grasp pose (unreachable, outside the limits or into the table)"
        q_grasp = ik_nearest(T @ inv, q_pre, cfg.limits, self.clear_of_table)
        if q_grasp is None:
            return None, "no IK solution for the grasp pose (unreachable, outside the limits or into the table)"
        approach = self.line_path(q_pre, T_pre, T) if cfg.straight_lines else None
        if approach is not None:
            q_grasp = approach[-1]
        elif np.abs(q_grasp - q_pre).max() > 1.0 or not self._line_ok(q_pre, q_grasp):
            return None, "no straight approach: the IK branch changes between pre-grasp and grasp"
        lift = self.line_path(q_grasp, T, T_lift) if cfg.straight_lines else None
        q_lift = lift[-1] if lift is not None else ik_nearest(T_lift @ inv, q_grasp, cfg.limits, self.clear_of_table)
        if q_lift is None:
            return None, "no IK solution for the lift pose"
        return GraspPlan(index, q_pre, q_grasp, q_lift, float(width), approach, lift), ""

    def opening(self, width: float) -> float:
        """How wide the gripper opens before the approach to a grasp of ``width`` (m)."""
        full = self.config.gripper.max_width
        margin = self.config.open_margin
        return full if margin is None else float(min(full, max(0.0, width) + margin))

    # -- execution -----------------------------------------------------------------------------
    def cancel(self) -> None:
        self._cancel = True

    def _move(self, q_goal: np.ndarray, phase: Phase, index: int, speed: float = 1.0,
              path: np.ndarray | None = None) -> tuple[bool, str]:
        """Move to ``q_goal`` (a joint-space move), or along ``path`` (K, 6) when given."""
        cfg = self.config
        # continue from the last setpoint (the controllers track setpoints: the commanded motion
        # stays continuous even when contact has deflected the arm); the measured joints at first
        q0 = self._commanded if self._commanded is not None else self.robot.joint_positions()
        limits = cfg.limits.scaled(speed, speed, speed)
        try:
            traj = (plan_motion(q0, q_goal, limits, cfg.period) if path is None
                    else plan_path(np.vstack([q0, path[1:]]), limits, cfg.period))
        except MotionError as exc:
            return False, f"{phase.name.lower()}: {exc}"
        n = len(traj.times)

        def stop() -> bool:
            return self._cancel

        self._feedback(phase, index, 0.0)

        done, err = self.robot.follow(traj, stop)   # the robot brakes smoothly itself when stopped
        self._feedback(phase, index, 1.0)
        self._commanded = traj.final if done == n else None
        if done < n:
            return False, "cancelled"
        if err > cfg.max_tracking_error:
            return False, f"{phase.name.lower()}: tracking error {err:.3f} rad over {cfg.max_tracking_error}"
        return True, ""

    def execute(self, grasps: list[tuple[np.ndarray, float]], measure_lift: Callable[[], float] | None = None,
                refused: dict[int, str] | None = None) -> ExecutionResult:
        """Try the candidates (T_base_grasp, width) in order; execute the first that has a motion
        plan. ``measure_lift()`` (optional) returns how high the object has risen (m), for the
        result (default: the TCP's rise above the grasp); the protocol judge lives outside.
        ``refused``: indices the caller already found invalid (bad quaternion, ...) -> reason;
        they are skipped with that reason and their entries in ``grasps`` are not read."""
        self._cancel = False
        self._commanded = None
        refused = refused or {}
        res = ExecutionResult()
        q_start = self.robot.joint_positions()
        self._feedback(Phase.PLANNING, -1, 0.0)
        plan = None
        for i, (T, w) in enumerate(grasps):
            plan, why = (None, refused[i]) if i in refused else self.plan_grasp(i, T, w, q_start)
            if plan is not None:
                break
            res.skipped.append((i, why))
        if plan is None:
            if not grasps:
                res.reason = "no candidate has a motion plan (no grasps given)"
            elif len(refused) >= len(grasps):
                res.reason = f"no valid candidate: all {len(grasps)} refused (see skipped reasons)"
            else:
                res.reason = f"no candidate has a motion plan ({len(grasps)} tried" + \
                    (f", {len(refused)} of them refused as invalid)" if refused else ")")
            return res
        res.grasp_index = plan.index
        t0 = time.perf_counter()
        # open before the approach: after an earlier grasp the fingers may still be closed
        self.robot.set_gripper(self.opening(plan.width))
        steps = [(plan.q_pre, Phase.APPROACH, 1.0, None),
                 (plan.q_grasp, Phase.GRASP, self.config.approach_speed, plan.approach_path)]
        for q, phase, speed, path in steps:
            ok, why = self._move(q, phase, plan.index, speed, path)
            if not ok:
                res.reason, res.cancelled = why, why == "cancelled"
                return res
            res.phase_times[phase.name.lower()] = time.perf_counter() - t0
        self._feedback(Phase.CLOSE, plan.index, 0.0)
        width = self.robot.set_gripper(0.0, self.config.grasp_force)
        if not self.robot.holding():
            res.reason = f"{MISSED} {width * 1e3:.1f} mm without holding the object"
            self.robot.set_gripper(self.config.gripper.max_width)
            self._move(plan.q_pre, Phase.RETURN, plan.index)
            self._move(q_start, Phase.RETURN, plan.index)
            return res
        ok, why = self._move(plan.q_lift, Phase.LIFT, plan.index, self.config.lift_speed, plan.lift_path)
        if measure_lift is not None:
            res.lift_height_reached = measure_lift()
        else:  # the TCP's rise above the grasp, from the joints reached
            z = [(forward_kinematics(q) @ self._T_tool0_tcp)[2, 3]
                 for q in (self.robot.joint_positions(), plan.q_grasp)]
            res.lift_height_reached = float(z[0] - z[1])
        if not ok:
            res.reason, res.cancelled = why, why == "cancelled"
            return res
        held_after_lift = self.robot.holding()
        ok, why = (self._move(q_start, Phase.RETURN, plan.index, self.config.return_speed)
                   if self.config.return_to_start else (True, ""))
        res.object_held = self.robot.holding()
        if not ok:
            res.reason, res.cancelled = why, why == "cancelled"
            return res
        self._feedback(Phase.DONE, plan.index, 1.0)
        res.success = res.object_held
        if not res.success:
            res.reason = ("the object slipped out of the gripper during the lift" if not held_after_lift
                          else "object dropped before the arm was back at the start")
        return res
