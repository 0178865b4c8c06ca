"""The project's tf buffer core: chains of frames, inverses, clear errors."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gpnet_ros.core.transform_tree import TransformLookupError, TransformTree


def _random_transform(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def test_lookup_composes_along_the_tree_both_ways():
    rng = np.random.default_rng(0)
    tree = TransformTree()
    T = {name: _random_transform(rng) for name in ("base_link", "tool0", "camera_link", "optical")}
    tree.set("world", "base_link", T["base_link"], static=True)
    tree.set("base_link", "tool0", T["tool0"])
    tree.set("world", "camera_link", T["camera_link"], static=True)
    tree.set("camera_link", "optical", T["optical"], static=True)
    T_world_tool0 = T["base_link"] @ T["tool0"]
    T_world_optical = T["camera_link"] @ T["optical"]
    np.testing.assert_allclose(tree.lookup("world", "tool0"), T_world_tool0, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("tool0", "optical"), np.linalg.inv(T_world_tool0) @ T_world_optical,
                               atol=1e-12)
    np.testing.assert_allclose(tree.lookup("optical", "tool0") @ tree.lookup("tool0", "optical"), np.eye(4),
                               atol=1e-12)
    np.testing.assert_allclose(tree.lookup("optical", "optical"), np.eye(4))
    # the newest transform of an edge replaces the old one (a moving joint)
    tree.set("base_link", "tool0", np.eye(4), stamp=2.0)
    np.testing.assert_allclose(tree.lookup("world", "tool0"), T["base_link"], atol=1e-12)
    assert tree.stamp("tool0") == 2.0 and tree.stamp("nowhere") is None


def test_unknown_and_unconnected_frames_are_clear_errors():
    tree = TransformTree()
    tree.set("world", "base_link", np.eye(4))
    tree.set("map", "odom", np.eye(4))
    with pytest.raises(TransformLookupError, match="frame 'mars' does not exist.*base_link"):
        tree.lookup("world", "mars")
    with pytest.raises(TransformLookupError, match="not connected"):
        tree.lookup("base_link", "odom")
    assert tree.can_transform("base_link", "world") and not tree.can_transform("odom", "world")


def test_bad_transforms_are_refused():
    tree = TransformTree()
    with pytest.raises(ValueError, match="two different frame names"):
        tree.set("a", "a", np.eye(4))
    with pytest.raises(ValueError, match="finite"):
        tree.set("a", "b", np.full((4, 4), np.nan))
