"""Cluttered scenes in the robot cell (gpnet_ros.sim.clutter): seeded piles and packed rows,
every object found by segmentation, the held object, removal."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from gpnet_ros.objects.procedural import generate_object
from gpnet_ros.segmentation.tabletop import segment_tabletop
from gpnet_ros.sim.clutter import PILE_AREA, ClutterScene
from gpnet_ros.sim.robot_world import RobotCell


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    out = tmp_path_factory.mktemp("objects")
    return [generate_object(cat, seed, out) for cat, seed in
            (("soda_can", 1001), ("mug", 1002), ("cuboid", 1008), ("bottle", 1003), ("tissue_box", 1004))]


def test_pile_is_seeded_at_rest_in_its_area_and_segments_into_objects(cell, models):
    scene = ClutterScene(cell)
    objs = scene.pile(models, seed=3)
    assert [o.name for o in objs] == [m.name for m in models]
    poses = np.array([scene.pose(o)[:3, 3] for o in objs])
    assert np.all(np.abs(poses[:, :2]) < PILE_AREA / 2 + 0.08) and np.all(poses[:, 2] < 0.2)
    assert len(scene.on_table()) == 5 and scene.held() is None
    # the same seed in a fresh cell, the same pile; another seed, another one (rebuilt in the
    # same client, PyBullet's new body ids move a pile by up to a few mm)
    fresh = RobotCell(cache_dir=Path(tempfile.mkdtemp()))
    try:
        twin = ClutterScene(fresh)
        assert np.array_equal(np.array([twin.pose(o)[:3, 3] for o in twin.pile(models, seed=3)]), poses)
    finally:
        fresh.close()
    other = np.array([scene.pose(o)[:3, 3] for o in scene.pile(models, seed=4)])
    assert not np.allclose(other, poses, atol=0.01)
    objs = scene.pile(models, seed=3)
    # the camera sees several objects (a pile may touch: at least three separate clusters)
    seg = segment_tabletop(cell.render_cloud())
    assert seg.ok and len(seg.objects) >= 3
    # taking one away
    scene.remove(scene.objects[0])
    assert len(scene.objects) == 4 and len(scene.on_table()) == 4
    scene.clear()


def test_packed_objects_stand_upright_side_by_side(cell, models):
    scene = ClutterScene(cell)
    objs = scene.packed(models[:4], seed=1)
    T = [scene.pose(o) for o in objs]
    assert all(t[2, 2] > 0.99 for t in T)                      # model z still up: upright
    xy = np.array([t[:2, 3] for t in T])
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(len(xy))
    assert d.min() > 0.05 and np.abs(xy).max() < PILE_AREA / 2
    # every object is seen as a cluster of its own, near where it stands (a mug's handle may
    # come out as a cluster more: the camera sees it apart from the body)
    seg = segment_tabletop(cell.render_cloud())
    T = cell.config.camera.matrix()
    bases = np.array([T[:3, :3] @ o.base + T[:3, 3] for o in seg.objects])[:, :2]
    assert seg.ok and 4 <= len(seg.objects) <= 6
    assert np.linalg.norm(xy[:, None] - bases[None], axis=-1).min(axis=1).max() < 0.04
    scene.clear()
    assert scene.objects == [] and not segment_tabletop(cell.render_cloud()).objects
