"""Waypoint trajectories resampled at the control period, as a joint trajectory controller does."""
from __future__ import annotations

import numpy as np
import pytest

from gpnet_ros.trajectories.resample import resample


def test_dense_samples_come_out_unchanged():
    period = 1 / 120
    t = np.arange(50) * period
    q = np.stack([np.sin(t), np.cos(t)], axis=1)
    v = np.stack([np.cos(t), -np.sin(t)], axis=1)
    out = resample(t, q, v, period)
    np.testing.assert_allclose(out.times, t, atol=1e-12)
    np.testing.assert_allclose(out.positions, q, atol=1e-12)


def test_sparse_waypoints_are_interpolated_through_the_points():
    t = np.array([0.0, 1.0, 2.5])
    q = np.array([[0.0], [1.0], [0.5]])
    v = np.array([[0.0], [0.5], [0.0]])
    out = resample(t, q, v, 0.01)
    assert out.duration == pytest.approx(2.5) and len(out.times) == 251
    for ti, qi in zip(t, q, strict=True):
        k = int(round(ti / 0.01))
        assert out.positions[k, 0] == pytest.approx(qi[0], abs=1e-9)
    assert np.all(np.abs(np.diff(out.positions[:, 0])) < 0.02)   # smooth: no jumps
    assert out.velocities[100, 0] == pytest.approx(0.5, abs=1e-6)


def test_a_late_first_point_starts_from_the_start_state_and_linear_without_velocities():
    out = resample(np.array([2.0]), np.array([[1.0, 2.0]]), None, 0.5, start=np.zeros(2))
    np.testing.assert_allclose(out.positions[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])


def test_bad_times_are_refused():
    with pytest.raises(ValueError, match="increase"):
        resample(np.array([0.0, 1.0, 1.0]), np.zeros((3, 1)), None, 0.1)
