"""ur_description's frames agree with the DH kinematics the planner and executor use."""
from __future__ import annotations

import numpy as np
import pytest

from gpnet_ros.kinematics.ur5 import forward_kinematics
from gpnet_ros.kinematics.ur_frames import BASE, BASE_LINK, T_BASE_LINK_BASE, TOOL0, chain, joint_transforms


def test_base_and_tool0_are_the_dh_frames():
    rng = np.random.default_rng(3)
    for q in rng.uniform(-np.pi, np.pi, size=(50, 6)):
        frames = chain(q)
        T_base_tool0 = np.linalg.inv(frames[BASE]) @ frames[TOOL0]
        np.testing.assert_allclose(T_base_tool0, forward_kinematics(q), atol=1e-9)


def test_base_link_is_the_dh_base_turned_half_a_turn():
    np.testing.assert_allclose(T_BASE_LINK_BASE[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    frames = chain(np.zeros(6))
    assert frames[BASE_LINK] is not None and np.allclose(frames[BASE], T_BASE_LINK_BASE)
    # at zero joints ur_description's arm lies along base_link's +x (the DH base's -x)
    assert frames[TOOL0][0, 3] > 0.8


def test_wrong_joint_count_is_refused():
    with pytest.raises(ValueError, match="6 joint positions"):
        joint_transforms([0.0] * 5)
