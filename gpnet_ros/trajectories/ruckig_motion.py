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


def plan_path(path: np.ndarray, limits: JointLimits = DEFAULT_LIMITS, period: float = 0.01) -> SampledTrajectory:
    """A motion from rest to rest along a joint path (K, n), waypoints at equal steps of the
    path parameter s in [0, 1] (e.g. IK of points evenly spaced on a straight TCP line): s(t) is
    Ruckig's time-optimal jerk-limited profile, with s's limits the joints' limits divided by the
    largest |dq/ds| (the path's curvature term is neglected: the joint paths of short straight
    TCP lines are nearly straight), and q(t) is the path interpolated linearly at s(t)."""
    from ruckig import Result, Ruckig, Trajectory

    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) < 2 or not np.all(np.isfinite(path)):
        raise MotionError(f"a path needs at least 2 finite waypoints, got shape {path.shape}")
    n = path.shape[1]
    if not all(limits.within(q) for q in path):
        raise MotionError("the path leaves the joint limits")
    k = len(path) - 1
    dq_ds = np.diff(path, axis=0) * k                      # (K-1, n) per segment
    peak = np.abs(dq_ds).max(axis=0)                        # (n,)
    if peak.max() < 1e-12:
        return SampledTrajectory(np.zeros(1), path[:1], np.zeros((1, n)), np.zeros((1, n)))
    scale = [min(lim[j] / peak[j] for j in range(n) if peak[j] > 1e-12)
             for lim in (limits.velocity, limits.acceleration, limits.jerk)]
    one = JointLimits((-1.0,), (2.0,), (scale[0],), (scale[1],), (scale[2],))
    inp = _input(1, [0.0], None, None, one)
    inp.target_position, inp.target_velocity, inp.target_acceleration = [1.0], [0.0], [0.0]
    traj = Trajectory(1)
    try:
        result = Ruckig(1).calculate(inp, traj)
    except RuntimeError as exc:
        raise MotionError(f"Ruckig rejected the path timing: {exc}") from exc
    if result not in (Result.Working, Result.Finished):
        raise MotionError(f"Ruckig could not time the path: {result}")
    s = _sample(traj, period)
    u = np.clip(s.positions[:, 0], 0.0, 1.0) * k
    seg = np.minimum(u.astype(int), k - 1)
    frac = (u - seg)[:, None]
    positions = path[seg] + frac * (path[seg + 1] - path[seg])
    positions[-1] = path[-1]
    velocities = dq_ds[seg] * s.velocities[:, :1]
    velocities[-1] = 0.0
    return SampledTrajectory(s.times, positions, velocities, dq_ds[seg] * s.accelerations[:, :1])
