"""Shared planning path: input checks, object frame, NMS."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import box_surface

from gpnet_ros.core.grasp_frame import GraspPoses
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.core.rotations import euler_to_rotation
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


def _hidden_box_view():
    """The -x face (x = -0.035, 0.05 wide, 0.06 high) of a 0.07 m deep box, as a camera low on
    the -x side sees it (object frame), and that camera's position."""
    rng = np.random.default_rng(4)
    face = np.column_stack([np.full(3000, -0.035), rng.uniform(-0.025, 0.025, 3000), rng.uniform(0.0, 0.06, 3000)])
    return face, np.array([-0.6, 0.0, 0.03])


def test_shadow_lies_behind_the_seen_surface_along_the_lines_of_sight():
    from gpnet_ros.gripper.checks import GripperChecks, voxel_downsample

    checks = GripperChecks()
    face, camera = _hidden_box_view()
    P = voxel_downsample(face, checks.voxel_size)
    S = checks.shadow(P, camera)
    assert len(S) > len(P)
    assert np.all(S[:, 0] > -0.035 + checks.shadow_gap - 1e-3) and np.all(S[:, 0] < -0.035 + 0.041)
    assert np.all(S[:, 2] > 0.002)
    assert len(checks.shadow(P, None)) == 0
    assert len(checks.shadow(P, np.array([-0.08, 0.0, 0.03]))) == 0   # 45 mm from the face: no sensor's place
    assert len(GripperChecks(shadow_tolerance=None).shadow(P, camera)) == 0


def test_a_finger_in_the_hidden_space_fails_the_checks_only_when_the_sensor_is_known():
    """A side grasp (approach +y) closing along x whose far pad would sit 12 mm behind the seen
    face, inside the unseen box: the cloud alone cannot rule it out, its shadow does."""
    from gpnet_ros.gripper.checks import GripperChecks
    from gpnet_ros.gripper.spec import GripperSpec

    face, camera = _hidden_box_view()
    spec = GripperSpec()
    x_c = -0.035 + 0.012 - 0.0425 - spec.pad_thickness / 2
    R = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    grasp = GraspSet(GraspPoses(np.array([[x_c, 0.0, 0.04]]), R[None], np.array([0.075])), np.array([1.0]))
    checks = GripperChecks()
    assert len(checks.collision_free(face, grasp)) == 1
    assert len(checks.collision_free(face, grasp, viewpoint=camera)) == 0
    assert len(GripperChecks(shadow_tolerance=None).collision_free(face, grasp, viewpoint=camera)) == 1
    # the same grasp turned to close across the face (along y) keeps its fingers beside the box
    turned = GraspSet(GraspPoses(np.array([[-0.03, 0.0, 0.04]]), np.column_stack(
        [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])[None], np.array([0.05])), np.array([1.0]))
    assert len(checks.collision_free(face, turned, viewpoint=camera)) == 1


def test_plan_grasps_passes_the_viewpoint_in_the_object_frame_and_refuses_a_bad_one():
    seen = {}

    class Recording(RandomPlanner):
        def plan(self, points, rng, viewpoint=None):
            seen["viewpoint"] = viewpoint
            return super().plan(points, rng)

    rng = np.random.default_rng(0)
    pts = rng.uniform([0.45, -0.03, 0.0], [0.55, 0.03, 0.1], (500, 3))
    res = plan_grasps(Recording(), PlanRequest(points=pts, frame="world", viewpoint=np.array([0.0, 0.0, 0.5])))
    assert res.status is PlanStatus.OK
    expected = (np.array([0.0, 0.0, 0.5]) - res.T_frame_object[:3, 3]) @ res.T_frame_object[:3, :3]
    assert np.allclose(seen["viewpoint"], expected)
    plan_grasps(Recording(), PlanRequest(points=pts, frame="world"))
    assert seen["viewpoint"] is None
    # a planner that takes no viewpoint is called without one
    assert plan_grasps(RandomPlanner(), PlanRequest(points=pts, viewpoint=np.zeros(3))).status is PlanStatus.OK
    bad = plan_grasps(RandomPlanner(), PlanRequest(points=pts, viewpoint=np.array([0.0, np.nan, 1.0])))
    assert bad.status is PlanStatus.BAD_FORMAT and "viewpoint" in bad.message


def test_a_gripper_whose_way_in_is_blocked_fails_the_checks():
    """A side grasp (approach +y, closing along x) on a 4 cm cube with a wall of points 20 cm
    behind it: at the grasp pose the gripper is clear of the wall, on its way in from the
    pre-grasp 10 cm back the palm passes through it. The sweep refuses the grasp (the wall as
    part of the cloud, and as the rest of the scene), the pose-only checks keep it, and a wall
    beyond the pre-grasp is not in the way."""
    from gpnet_ros.gripper.checks import GripperChecks

    rng = np.random.default_rng(8)
    cube = _box_surface((0.0, 0.0, 0.0), (0.04, 0.04, 0.04), 2000, 6)

    def wall(y: float) -> np.ndarray:
        return np.column_stack([rng.uniform(-0.04, 0.04, 600), np.full(600, y), rng.uniform(0.005, 0.07, 600)])

    side = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    grasp = GraspSet(GraspPoses(np.array([[0.0, 0.0, 0.035]]), side[None], np.array([0.04])), np.array([1.0]))
    checks, pose_only = GripperChecks(), GripperChecks(approach_sweep=0.0)
    assert checks.approach_sweep == 0.1
    palm_back = -checks.gripper.tcp_depth
    assert len(checks.collision_free(cube, grasp)) == 1
    near = wall(palm_back - 0.06)                          # behind the palm, before the pre-grasp's
    assert len(pose_only.collision_free(np.concatenate([cube, near]), grasp)) == 1
    assert len(checks.collision_free(np.concatenate([cube, near]), grasp)) == 0
    assert pose_only.clear_of_points(near, grasp)[0] and not checks.clear_of_points(near, grasp)[0]
    far = wall(palm_back - 0.1 - 0.02)                    # behind the pre-grasp's palm
    assert len(checks.collision_free(np.concatenate([cube, far]), grasp)) == 1
    assert checks.clear_of_points(far, grasp)[0]


@pytest.mark.parametrize("sweep", [0.0, 0.1])
def test_cloud_counts_equal_a_point_by_point_box_test(sweep):
    """The vectorised in-gripper and between-pad counts equal a plain per-grasp test of the boxes
    the docstring names (swept back along -approach by ``sweep``); without ``support`` only the
    hits are counted. The box samples are built once per checks object and cannot be changed by
    a caller."""
    from scipy.spatial.transform import Rotation

    from gpnet_ros.gripper.checks import GripperChecks

    checks = GripperChecks()
    g, m = checks.gripper, checks.collision_margin
    rng = np.random.default_rng(11)
    P = rng.uniform(-0.08, 0.08, (1500, 3))
    n = 700                                            # more than one block of grasps
    centres = rng.uniform(-0.03, 0.03, (n, 3))
    centres[::4] += 0.3                                # a quarter of the grippers away from every point
    R = Rotation.random(n, random_state=3).as_matrix()
    width = rng.uniform(0.01, 0.08, n)
    opening = checks.opening(width)
    hits, support = checks.cloud_counts(P, centres, R, width, opening, sweep=sweep)
    depth = max(g.pad_thickness, g.finger_setback + g.finger_thickness)
    want_hits, want_support = np.zeros(n, int), np.zeros(n, int)
    for i in range(n):
        x, y, z = ((P - centres[i]) @ R[i]).T
        ax, ay, half = np.abs(x), np.abs(y), opening[i] / 2
        finger = ((ay <= g.pad_width / 2 + m) & (ax >= half - m) & (ax <= half + depth + m)
                  & (z >= -g.palm_offset - sweep - m) & (z <= g.pad_length / 2 + m))
        palm = ((z <= -g.palm_offset + m) & (z >= -g.tcp_depth - sweep - m)
                & (ax <= g.palm_size[0] / 2 + m) & (ay <= g.palm_size[1] / 2 + m))
        want_hits[i] = np.sum(finger | palm)
        want_support[i] = np.sum((ax <= width[i] / 2 + 0.003) & (ay <= g.pad_width / 2)
                                 & (np.abs(z) <= g.pad_length / 2))
    # float64 on both sides: the same counts
    assert np.array_equal(hits, want_hits) and np.array_equal(support, want_support)
    assert want_hits.max() > 0 and want_support.max() > 0 and (want_hits == 0).any()
    only_hits, none = checks.cloud_counts(P, centres, R, width, opening, support=False, sweep=sweep)
    assert np.array_equal(only_hits, hits) and not none.any()
    # with a limit each grasp stops at limit + 1 hits: the same verdict against the limit
    capped, _ = checks.cloud_counts(P, centres, R, width, opening, limit=2, sweep=sweep)
    assert np.array_equal(capped, np.minimum(want_hits, 3)) and (want_hits > 3).any()
    local, side = checks.box_samples("volume")
    assert checks.box_samples("volume")[0] is local and not local.flags.writeable
    assert len(checks.box_samples("corners")[0]) == 8 * len(checks.boxes())


def test_heightmap_check_equals_every_sample_point():
    """clear_of_heightmap (compiled, stopping at the first sample inside) gives the verdicts of
    every box sample moved into place and tested against HeightMap.solid."""
    from scipy.spatial.transform import Rotation

    from gpnet_ros.gripper.checks import GripperChecks, HeightMap

    checks = GripperChecks()
    rng = np.random.default_rng(5)
    xy = rng.uniform(-0.04, 0.04, (3000, 2))
    P = np.column_stack([xy, 0.06 - 10.0 * (xy ** 2).sum(axis=1)])   # a dome on the table
    hmap = HeightMap.build(P, checks.heightmap_cell, close_radius=1)
    n = 3000
    R = Rotation.random(n, random_state=2).as_matrix()
    centres = rng.uniform([-0.08, -0.08, 0.0], [0.08, 0.08, 0.12], (n, 3))
    opening = rng.uniform(0.0, checks.gripper.max_width, n)
    local, side = checks.box_samples("volume")
    world = checks.to_world(centres, R, opening, local, side)
    want = ~hmap.solid(world.astype(float), checks.heightmap_tolerance).any(axis=1)
    got = checks.clear_of_heightmap(centres, R, opening, hmap)
    assert 0.2 < got.mean() < 0.8
    assert np.array_equal(got, want)
    assert len(checks.clear_of_heightmap(centres[:0], R[:0], opening[:0], hmap)) == 0


def test_table_clearance_in_closed_form_equals_every_corner():
    """clear_of_table_at takes each box's lowest corner in closed form: the same verdicts as the
    lowest of its 8 corners moved into place, over random poses and openings."""
    from scipy.spatial.transform import Rotation

    from gpnet_ros.gripper.checks import GripperChecks

    checks = GripperChecks()
    rng = np.random.default_rng(0)
    n = 20000
    R = Rotation.random(n, random_state=1).as_matrix()
    centres = rng.uniform([-0.1, -0.1, -0.02], [0.1, 0.1, 0.15], (n, 3))
    opening = rng.uniform(0.0, checks.gripper.max_width, n)
    local, side = checks.box_samples("corners")
    lowest = checks.to_world(centres, R, opening, local, side)[..., 2].min(axis=1)
    got = checks.clear_of_table_at(centres, R, opening)
    assert 0.2 < got.mean() < 0.8
    far = np.abs(lowest - checks.table_clearance) > 1e-6   # float32 corners: rounding at the limit
    assert np.array_equal(got[far], (lowest >= checks.table_clearance)[far])
