"""Waypoint trajectories (a MoveIt plan: a few points at arbitrary times) as the control-period
samples a joint controller tracks, the way ros2_controllers' JointTrajectoryController
interpolates them: cubic Hermite between points that carry velocities, linear between points
that do not. A first point after t = 0 is reached from the start state (at rest).

Shapes: times (K,), positions / velocities (K, n); radians, seconds.
"""
from __future__ import annotations

import numpy as np

from gpnet_ros.trajectories.ruckig_motion import SampledTrajectory


def resample(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray | None, period: float,
             start: np.ndarray | None = None) -> SampledTrajectory:
    """Samples every ``period`` s from 0 to the last point's time (both included). ``start``
    (n,): the joints at t = 0 when the first point is later than 0 (default: the first point).
    ``velocities`` None: piecewise linear. Points at multiples of ``period`` come out exactly."""
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    v = None if velocities is None else np.asarray(velocities, dtype=float)
    if t.ndim != 1 or q.shape[:1] != t.shape or (v is not None and v.shape != q.shape) or len(t) == 0:
        raise ValueError("times (K,), positions and velocities (K, n) must agree")
    if np.any(np.diff(t) <= 0) or t[0] < 0:
        raise ValueError("times must be >= 0 and increase strictly")
    if t[0] > 1e-9:   # reach the first point from the start state
        q0 = q[0] if start is None else np.asarray(start, dtype=float)
        t, q = np.concatenate([[0.0], t]), np.vstack([q0, q])
        v = None if v is None else np.vstack([np.zeros(q.shape[1]), v])
    n_samples = int(np.floor(t[-1] / period + 1e-6)) + 1
    ts = np.arange(n_samples) * period
    if ts[-1] < t[-1] - 1e-9:
        ts = np.append(ts, t[-1])
    seg = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, max(len(t) - 2, 0))
    if len(t) == 1:
        pos = np.repeat(q[:1], len(ts), axis=0)
        vel = np.zeros_like(pos)
    else:
        h = (t[seg + 1] - t[seg])[:, None]
        s = ((ts - t[seg])[:, None] / h).clip(0.0, 1.0)
        q_a, q_b = q[seg], q[seg + 1]
        if v is None:
            pos = q_a + s * (q_b - q_a)
            vel = (q_b - q_a) / h
        else:
            v_a, v_b = v[seg] * h, v[seg + 1] * h   # tangents scaled to the unit interval
            h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
            pos = h00 * q_a + h10 * v_a + h01 * q_b + h11 * v_b
            d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
            vel = (d00 * q_a + d10 * v_a + d01 * q_b + d11 * v_b) / h
    acc = np.gradient(vel, ts, axis=0) if len(ts) > 1 else np.zeros_like(vel)
    return SampledTrajectory(ts, pos, vel, acc)
