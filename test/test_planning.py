"""Shared planning path: input checks, object frame, NMS."""
from __future__ import annotations

import numpy as np
from conftest import box_surface

from gpnet_ros.core.grasp_geometry import GraspPoses, euler_to_rotation
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.planning.nms import nms, nms_keep
from gpnet_ros.planning.random_planner import RandomPlanner
from gpnet_ros.planning.registry import PlanRequest, PlanStatus, plan_grasps


def _set(centres, eulers, scores):
    n = len(centres)
    return GraspSet(GraspPoses(np.asarray(centres, float),
                               euler_to_rotation(np.asarray(eulers, float)).reshape(n, 3, 3),
                               np.full(n, 0.05)), scores)


def test_nms_keeps_best_of_near_duplicates_and_far_apart_ones():
    g = _set([[0, 0, 0], [0.01, 0, 0], [0.2, 0, 0], [0.0, 0.0, 0.01]],
             [[0, 0, 0], [0, 0, 0.2], [0, 0, 0], [0, 0, np.deg2rad(90)]],
             [0.5, 0.9, 0.4, 0.3])
    keep = nms_keep(g)
    # 1 (best) suppresses 0 (10 mm, 0.2 rad); 2 is far; 3 is near but turned 90 deg: kept
    assert keep.tolist() == [1, 2, 3]


def test_nms_respects_jaw_symmetry():
    """Turned 180 deg about its approach axis a grasp is the same grasp (suppressed); turned 90 deg
    it closes across the other way (kept), under both rotation rules."""
    g = _set([[0, 0, 0], [0, 0, 0]], [[0, 0, 0], [0, 0, 0]], [0.9, 0.8])
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for turn, kept in ((np.diag([-1.0, -1.0, 1.0]), 1), (quarter, 2)):
        R = g.rotations.copy()
        R[1] = R[1] @ turn
        for rule in ("euler", "geodesic"):
            assert len(nms(GraspSet(GraspPoses(g.centres, R, g.widths), g.scores), rule=rule)) == kept, (kept, rule)


def test_plan_grasps_object_frame_round_trip_and_bad_inputs():
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.45, -0.03, 0.0], [0.55, 0.03, 0.1], (500, 3))
    res = plan_grasps(RandomPlanner(), PlanRequest(points=pts, max_grasps=10, frame="world"))
    assert res.status is PlanStatus.OK and 0 < len(res.grasps) <= 10
    assert res.grasps.frame == "world"
    assert np.all(np.diff(res.grasps.scores) <= 0)
    np.testing.assert_allclose(res.T_frame_object[:3, 3], [*pts.mean(0)[:2], 0.0])
    assert np.linalg.norm(res.grasps.centres - pts.mean(0), axis=1).max() < 0.12
    again = plan_grasps(RandomPlanner(), PlanRequest(points=pts, max_grasps=10, frame="world"))
    np.testing.assert_array_equal(again.grasps.centres, res.grasps.centres)

    assert plan_grasps(RandomPlanner(), PlanRequest(points=np.zeros((0, 3)))).status is PlanStatus.EMPTY_INPUT
    assert plan_grasps(RandomPlanner(), PlanRequest(points=np.full((5, 3), np.nan))).status is PlanStatus.EMPTY_INPUT
    assert plan_grasps(RandomPlanner(), PlanRequest(points=np.zeros((5, 2)))).status is PlanStatus.BAD_FORMAT
    far = plan_grasps(RandomPlanner(), PlanRequest(points=pts * 10))
    assert far.status is PlanStatus.OUT_OF_WORKSPACE and "segment" in far.message


def test_plan_grasps_bounds_huge_clouds():
    from gpnet_ros.planning.registry import MAX_POINTS

    seen = []

    class Counting(RandomPlanner):
        def plan(self, points, rng):
            seen.append(len(points))
            return super().plan(points, rng)

    pts = np.random.default_rng(1).uniform(-0.05, 0.05, (300_000, 3)) + [0, 0, 0.05]
    res = plan_grasps(Counting(num_grasps=50), PlanRequest(points=pts))
    assert res.status is PlanStatus.OK and seen == [MAX_POINTS]   # the planner saw a subsample


class _Broken:
    name = "broken"

    def plan(self, points, rng):
        raise RuntimeError("boom")


def test_planner_failure_is_reported_not_raised():
    res = plan_grasps(_Broken(), PlanRequest(points=np.zeros((10, 3)) + [0, 0, 0.05]))
    assert res.status is PlanStatus.INTERNAL_ERROR and "boom" in res.message


def _box_surface(centre, size, n, seed):
    return box_surface(centre, size, n, np.random.default_rng(seed))


def test_grasps_that_would_hit_the_rest_of_the_scene_are_dropped():
    """A 5 cm box with a second one 2.5 cm away along +x: with the neighbour as obstacles, no
    grasp closes along x any more (the +x finger would enter it), grasps along y stay; an
    obstacle all around leaves none, with the reason."""
    from gpnet_ros.planning.antipodal_planner import AntipodalPlanner

    obj = _box_surface((0.0, 0.0, 0.0), (0.05, 0.05, 0.08), 3000, 1)
    neighbour = _box_surface((0.075, 0.0, 0.0), (0.05, 0.05, 0.08), 3000, 2)
    planner = AntipodalPlanner()

    def along_x(result):
        return np.abs(result.grasps.rotations[:, :, 0] @ [1.0, 0.0, 0.0]) > 0.9

    free = plan_grasps(planner, PlanRequest(points=obj, max_grasps=50, seed=3))
    assert free.status is PlanStatus.OK and along_x(free).any() and "obstacle_rejected" not in free.planner_stats
    blocked = plan_grasps(planner, PlanRequest(points=obj, max_grasps=50, seed=3, obstacles=neighbour))
    assert blocked.status is PlanStatus.OK and not along_x(blocked).any()
    assert blocked.planner_stats["obstacle_rejected"] > 0
    assert "obstacles" in blocked.timings_s and "obstacles" not in free.timings_s
    far = plan_grasps(planner, PlanRequest(points=obj, max_grasps=50, seed=3, obstacles=neighbour + [1.0, 0, 0]))
    assert np.allclose(far.grasps.centres, free.grasps.centres) and far.planner_stats["obstacle_rejected"] == 0
    ring = np.concatenate([_box_surface((dx, dy, 0.0), (0.05, 0.05, 0.12), 2000, 5)
                           for dx in (-0.06, 0.0, 0.06) for dy in (-0.06, 0.0, 0.06) if dx or dy])
    walled = plan_grasps(planner, PlanRequest(points=obj, max_grasps=50, seed=3, obstacles=ring))
    assert walled.status is PlanStatus.NO_GRASPS and "rest of the scene" in walled.message
