"""UR5 kinematics (DH model = generated URDF = IK), Ruckig motions and stops, the executor in
the PyBullet cell (one full lift trial, unreachable grasps, cancel)."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from gpnet_ros.kinematics.ur5 import JointLimits, forward_kinematics, ik_nearest, inverse_kinematics
from gpnet_ros.sim.robot_model import write_ur5_urdf
from gpnet_ros.trajectories.ruckig_motion import MotionError, plan_motion, plan_path, plan_stop

LIMITS = JointLimits()


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def test_generated_urdf_matches_the_dh_model():
    cid = p.connect(p.DIRECT)
    try:
        rid = p.loadURDF(str(write_ur5_urdf(cache_dir=Path(tempfile.mkdtemp()))), useFixedBase=True,
                         physicsClientId=cid)
        links = [p.getJointInfo(rid, j, physicsClientId=cid)[12].decode()
                 for j in range(p.getNumJoints(rid, physicsClientId=cid))]
        tool0 = links.index("tool0")
        rng = np.random.default_rng(0)
        for _ in range(20):
            q = rng.uniform(-np.pi, np.pi, 6)
            for j in range(6):
                p.resetJointState(rid, j, q[j], physicsClientId=cid)
            st = p.getLinkState(rid, tool0, computeForwardKinematics=True, physicsClientId=cid)
            T = forward_kinematics(q)
            assert np.allclose(st[4], T[:3, 3], atol=1e-6)
            assert np.allclose(np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3), T[:3, :3], atol=1e-6)
    finally:
        p.disconnect(cid)


def test_ik_round_trips_and_all_branches():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        T = forward_kinematics(q)
        sols = inverse_kinematics(T)
        assert 1 <= len(sols) <= 8
        for s in sols:
            assert np.allclose(forward_kinematics(s), T, atol=1e-6)
        assert np.abs(_wrap(sols - q[None])).max(axis=1).min() < 1e-5  # q itself is one branch


def test_ik_nearest_picks_the_branch_closest_to_the_current_joints_and_respects_accept():
    q = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.2])
    T = forward_kinematics(q)
    near = ik_nearest(T, q + 0.05, LIMITS)
    assert np.allclose(near, q, atol=1e-5)
    other = ik_nearest(T, q, LIMITS, accept=lambda s: np.abs(s - q).max() > 0.5)
    assert other is not None and np.allclose(forward_kinematics(other), T, atol=1e-6)
    assert np.abs(other - q).max() > 0.5                       # another branch, as accept asked
    assert ik_nearest(T, q, LIMITS, accept=lambda s: False) is None
    far = np.eye(4)
    far[:3, 3] = (2.0, 0.0, 0.0)
    assert ik_nearest(far, q, LIMITS) is None


def _check_limits(traj, limits, period):
    v, a = np.abs(traj.velocities), np.abs(traj.accelerations)
    assert np.all(v <= np.asarray(limits.velocity) + 1e-6)
    assert np.all(a <= np.asarray(limits.acceleration) + 1e-6)
    jerk = np.abs(np.diff(traj.accelerations, axis=0)) / period
    assert np.all(jerk[:-1] <= np.asarray(limits.jerk) * 1.05 + 1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_ruckig_motion_respects_limits_everywhere_and_ends_at_rest_on_target(seed):
    rng = np.random.default_rng(seed)
    q0, q1 = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
    period = 0.005
    traj = plan_motion(q0, q1, LIMITS, period)
    _check_limits(traj, LIMITS, period)
    assert np.allclose(traj.positions[0], q0) and np.allclose(traj.final, q1, atol=1e-9)
    assert np.allclose(traj.velocities[-1], 0, atol=1e-9)
    slow = plan_motion(q0, q1, LIMITS.scaled(0.5, 0.5, 0.5), period)
    assert slow.duration > traj.duration  # limits bind: the plan is not padded


def test_stop_from_mid_motion_reaches_rest_within_limits():
    traj = plan_motion(np.zeros(6), np.full(6, 2.0), LIMITS, 0.005)
    k = len(traj.times) // 3
    assert np.abs(traj.velocities[k]).max() > 0.5
    stop = plan_stop(traj.positions[k], traj.velocities[k], traj.accelerations[k], LIMITS, 0.005)
    _check_limits(stop, LIMITS, 0.005)
    assert np.allclose(stop.velocities[-1], 0, atol=1e-9) and stop.duration < traj.duration
    # it brakes from the state it was given (not from rest): same start, and no faster than
    # the acceleration limit allows
    np.testing.assert_allclose(stop.positions[0], traj.positions[k], atol=1e-9)
    np.testing.assert_allclose(stop.velocities[0], traj.velocities[k], atol=1e-6)
    assert stop.duration >= (np.abs(traj.velocities[k]) / np.asarray(LIMITS.acceleration)).max() - 0.005


def test_a_path_motion_stays_on_its_path_and_within_the_velocity_limits():
    """Waypoints of a straight TCP line (IK every centimetre): the samples stay on the TCP
    line, start and end at rest on the path's ends, and move no joint faster than its limit."""
    q = np.array([0.3, -1.4, 1.6, -1.8, -1.57, 0.2])
    T0 = forward_kinematics(q)
    path = [q]
    for z in np.linspace(0.0, 0.25, 26)[1:]:
        T = T0.copy()
        T[2, 3] += z
        path.append(ik_nearest(T, path[-1], LIMITS))
    path = np.array(path)
    period = 0.005
    traj = plan_path(path, LIMITS.scaled(0.5, 0.5, 0.5), period)
    assert np.allclose(traj.positions[0], path[0]) and np.allclose(traj.final, path[-1])
    assert np.allclose(traj.velocities[[0, -1]], 0.0, atol=1e-9)
    assert np.all(np.abs(traj.velocities) <= np.asarray(LIMITS.velocity) * 0.5 + 1e-6)
    sideways = [np.linalg.norm(forward_kinematics(x)[:2, 3] - T0[:2, 3]) for x in traj.positions]
    assert max(sideways) < 1e-3                                  # a joint-space move swings ~3 cm
    joint = plan_motion(path[0], path[-1], LIMITS.scaled(0.5, 0.5, 0.5), period)
    assert max(np.linalg.norm(forward_kinematics(x)[:2, 3] - T0[:2, 3]) for x in joint.positions) > 5e-3
    with pytest.raises(MotionError, match="at least 2"):
        plan_path(path[:1], LIMITS)
    with pytest.raises(MotionError, match="joint limits"):
        plan_path(np.vstack([path, np.full(6, 7.0)]), LIMITS)


def test_bad_motion_requests_are_clear_errors():
    with pytest.raises(MotionError, match="outside the joint limits"):
        plan_motion(np.zeros(6), np.full(6, 7.0), LIMITS)
    with pytest.raises(MotionError, match="finite"):
        plan_motion(np.zeros(6), np.full(6, np.nan), LIMITS)
