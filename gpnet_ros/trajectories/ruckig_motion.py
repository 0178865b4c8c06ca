"""Joint-space motions planned with Ruckig (community edition; no intermediate waypoints, which
would call a cloud service): point-to-point trajectories that are time-optimal and jerk-limited
within the given limits, sampled at the control rate, and smooth stops for cancellation.

Arrays: positions/velocities/accelerations (T, n) at times (T,) seconds from the start.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpnet_ros.kinematics.ur5 import JointLimits

DEFAULT_LIMITS = JointLimits()


class MotionError(RuntimeError):
    """Ruckig could not plan the motion (invalid input, limits, ...); the message says why."""


@dataclass(frozen=True)
class SampledTrajectory:
    times: np.ndarray           # (T,) s, times[0] = 0, spaced by the control period (last = duration)
    positions: np.ndarray       # (T, n) rad
    velocities: np.ndarray      # (T, n) rad/s
    accelerations: np.ndarray   # (T, n) rad/s^2

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]

    def prefix(self, t: float) -> "SampledTrajectory":
        """The samples up to time ``t`` (at least the first)."""
        k = max(1, int(np.searchsorted(self.times, t, side="right")))
        return SampledTrajectory(self.times[:k], self.positions[:k], self.velocities[:k], self.accelerations[:k])


def _input(n: int, q0, v0, a0, limits: JointLimits):
    from ruckig import InputParameter

    inp = InputParameter(n)
    inp.current_position = [float(x) for x in q0]
    inp.current_velocity = [float(x) for x in (np.zeros(n) if v0 is None else v0)]
    inp.current_acceleration = [float(x) for x in (np.zeros(n) if a0 is None else a0)]
    inp.max_velocity = list(limits.velocity[:n])
    inp.max_acceleration = list(limits.acceleration[:n])
    inp.max_jerk = list(limits.jerk[:n])
    return inp


def _sample(traj, period: float) -> SampledTrajectory:
    duration = float(traj.duration)
    times = np.arange(0.0, duration, period)
    times = np.append(times, duration) if len(times) == 0 or times[-1] < duration - 1e-9 else times
    pos, vel, acc = zip(*(traj.at_time(float(t)) for t in times), strict=True)
    return SampledTrajectory(times, np.array(pos), np.array(vel), np.array(acc))


def plan_motion(q_start: np.ndarray, q_goal: np.ndarray, limits: JointLimits = DEFAULT_LIMITS, period: float = 0.01,
                v_start: np.ndarray | None = None, a_start: np.ndarray | None = None) -> SampledTrajectory:
    """Time-optimal jerk-limited motion from (q_start, v_start, a_start) to rest at ``q_goal``."""
    from ruckig import Result, Ruckig, Trajectory

    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    n = len(q_start)
    if q_goal.shape != (n,) or not (np.all(np.isfinite(q_start)) and np.all(np.isfinite(q_goal))):
        raise MotionError(f"start {q_start.tolist()} / goal {q_goal.tolist()} must be {n} finite joint values")
    if not limits.within(q_goal):
        raise MotionError(f"goal {np.round(q_goal, 3).tolist()} is outside the joint limits")
    inp = _input(n, q_start, v_start, a_start, limits)
    inp.target_position = [float(x) for x in q_goal]
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    traj = Trajectory(n)
    try:
        result = Ruckig(n).calculate(inp, traj)
    except RuntimeError as exc:  # ruckig raises on invalid input
        raise MotionError(f"Ruckig rejected the motion: {exc}") from exc
    if result not in (Result.Working, Result.Finished):
        raise MotionError(f"Ruckig could not plan the motion: {result}")
    return _sample(traj, period)


def plan_stop(q: np.ndarray, v: np.ndarray, a: np.ndarray, limits: JointLimits = DEFAULT_LIMITS,
              period: float = 0.01) -> SampledTrajectory:
    """The time-optimal jerk-limited stop from the state (q, v, a): velocity and acceleration to
    zero within the limits (Ruckig's velocity interface)."""
    from ruckig import ControlInterface, Result, Ruckig, Trajectory

    n = len(q)
    inp = _input(n, q, v, a, limits)
    inp.control_interface = ControlInterface.Velocity
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    traj = Trajectory(n)
    result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise MotionError(f"Ruckig could not plan the stop: {result}")
    return _sample(traj, period)
