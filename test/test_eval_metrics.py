"""The paper's metrics on hand-made cases, and the harness's simulation path."""
from __future__ import annotations

import numpy as np
import pytest

from gpnet_ros.core.grasp_frame import GraspPoses
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.core.rotations import euler_to_rotation
from gpnet_ros.eval.metrics import match_matrix, rates_at_k, rule_based, top_count


def _set(centres, eulers, scores=None):
    n = len(centres)
    R = euler_to_rotation(np.asarray(eulers, float)).reshape(n, 3, 3)
    return GraspSet(GraspPoses(np.asarray(centres, float), R, np.full(n, 0.05)),
                    np.linspace(1, 0, n) if scores is None else scores)


def test_top_count():
    assert [top_count(10, k) for k in (10, 30, 50, 100)] == [1, 3, 5, 10]
    assert [top_count(7, k) for k in (10, 30, 50, 100)] == [1, 3, 4, 7]
    assert top_count(0, 10) == 0


def test_rule_based_on_a_hand_made_case():
    # ground truth: 4 positives along x, all orientation 0
    gt = _set([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]], [[0, 0, 0]] * 4)
    # 10 predictions, best first:
    #  0: on gt0 (match)            1: 20 mm from gt1 (match)   2: 30 mm from gt1 (no: > 25 mm)
    #  3: on gt2 but yaw 40 deg (no) 4: on gt2 yaw 20 deg (match) 5: on gt0 again (match, no new coverage)
    #  6..9: far away (no)
    pred = _set([[0, 0, 0], [0.12, 0, 0], [0.13, 0, 0], [0.2, 0, 0], [0.2, 0, 0], [0, 0, 0.01],
                 [1, 1, 1], [1, 1, 1.1], [1, 1, 1.2], [1, 1, 1.3]],
                [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, np.deg2rad(40)], [0, 0, np.deg2rad(20)], [0, 0, 0],
                 [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    r = rule_based(pred, gt.centres, gt.rotations)
    # top 1: [0] -> success 1/1, covers gt0 -> 1/4
    # top 3: [0,1,2] -> 2/3, covers gt0, gt1 -> 2/4
    # top 5: [0..4] -> 3/5, covers gt0, gt1, gt2 -> 3/4
    # top 10: 4/10, covers 3/4
    assert r.success == pytest.approx({10: 1.0, 30: 2 / 3, 50: 3 / 5, 100: 4 / 10})
    assert r.coverage == pytest.approx({10: 0.25, 30: 0.5, 50: 0.75, 100: 0.75})


def test_ground_truth_fed_back_scores_one_and_symmetry_is_respected():
    rng = np.random.default_rng(0)
    gt = _set(rng.uniform(-0.05, 0.05, (30, 3)), rng.uniform(-np.pi / 2, np.pi / 2, (30, 3)))
    r = rule_based(gt, gt.centres, gt.rotations)
    assert all(v == 1.0 for v in r.success.values()) and r.coverage[100] == 1.0
    flipped = GraspSet(GraspPoses(gt.centres, gt.rotations @ np.diag([-1.0, -1.0, 1.0]), gt.widths), gt.scores)
    assert rule_based(flipped, gt.centres, gt.rotations).success[100] == 1.0
    assert match_matrix(flipped.centres, flipped.rotations, gt.centres, gt.rotations, rule="geodesic").diagonal().all()


def test_empty_inputs():
    gt = _set([[0, 0, 0]], [[0, 0, 0]])
    r = rule_based(GraspSet.empty(), gt.centres, gt.rotations)
    assert r.success[10] == 0.0 and r.coverage[100] == 0.0
    assert rates_at_k(np.zeros(0, bool)) == {10: 0.0, 30: 0.0, 50: 0.0, 100: 0.0}
    assert rates_at_k(np.array([True, False, False, True])) == {10: 1.0, 30: 0.5, 50: 0.5, 100: 0.5}


def test_sim_success_known_good_is_one_and_mid_air_is_zero(tmp_path):
    from gpnet_ros.core.grasp_frame import contacts_to_pose
    from gpnet_ros.core.trial_label import TrialLabel
    from gpnet_ros.eval.harness import simulate
    from gpnet_ros.eval.metrics import rates_at_k
    from gpnet_ros.objects.procedural import generate_object
    from gpnet_ros.sim.world import TrialWorld

    model = generate_object("cylinder", 3, tmp_path)
    with TrialWorld() as world:
        stable = world.settle(model, 0)
        # a top-down grasp across the object's narrowest horizontal extent at 60% of its height
        import trimesh

        mesh = trimesh.load(model.mesh_path, force="mesh")
        mesh.apply_transform(stable.T_object_model)
        lo, hi = mesh.bounds
        z = lo[2] + 0.6 * (hi[2] - lo[2])
        axis = 0 if hi[0] - lo[0] < hi[1] - lo[1] else 1
        c1, c2 = np.array([0.0, 0.0, z]), np.array([0.0, 0.0, z])
        c1[axis], c2[axis] = lo[axis], hi[axis]
        good = GraspSet(contacts_to_pose(c1, c2, 0.0), [1.0])
        air = GraspSet(contacts_to_pose(c1 + [0, 0, 0.3], c2 + [0, 0, 0.3], 0.0), [1.0])
        assert simulate(world, stable, good).tolist() == [TrialLabel.SUCCESS]
        assert simulate(world, stable, air).tolist() == [TrialLabel.UNTOUCHED]
        labels = simulate(world, stable, GraspSet(
            GraspPoses(np.r_[good.centres, air.centres], np.r_[good.rotations, air.rotations],
                       np.r_[good.widths, air.widths]), [1.0, 0.5]))
        assert rates_at_k(labels == TrialLabel.SUCCESS) == {10: 1.0, 30: 1.0, 50: 1.0, 100: 0.5}


def test_paired_difference_interval():
    from gpnet_ros.eval.metrics import paired_difference

    a = np.array([1.0, 0.5, 0.75, 1.0, 0.25, 0.5])
    same = paired_difference(a, a)
    assert same.mean == same.low == same.high == 0.0 and same.samples == 6
    up = paired_difference(a + 0.1, a)       # the same shift on every object: no spread
    assert up.mean == pytest.approx(0.1) and up.low == pytest.approx(0.1) and up.high == pytest.approx(0.1)
    rng = np.random.default_rng(0)
    noisy = paired_difference(rng.uniform(size=40), rng.uniform(size=40))
    assert noisy.low < noisy.mean < noisy.high and noisy.low < 0 < noisy.high   # two draws of one law
    x, y = rng.uniform(size=40), rng.uniform(size=40)
    assert paired_difference(x, y, seed=3) == paired_difference(x, y, seed=3)      # seeded
    assert paired_difference(x, y, seed=3) != paired_difference(x, y, seed=4)
    for bad in (([], []), ([0.5], [0.5, 0.5])):                                      # no broadcasting
        with pytest.raises(ValueError, match="equal-length, non-empty"):
            paired_difference(*bad)


def test_report_compares_each_planner_with_the_baseline_object_by_object():
    from gpnet_ros.eval.report import markdown_table

    def planner(sim10):
        rows = {f"o{i}": {"category": "c", "rule_success": None, "rule_coverage": None,
                          "sim_success": {"10": v}, "grasps_per_view": 1.0, "statuses": []}
                for i, v in enumerate(sim10)}
        rates = {"rule_success": None, "rule_coverage": None, "sim_success": {"10": float(np.mean(sim10))}}
        return {"overall": rates, "overall_graspable": rates, "by_category": {"c": rates}, "per_object": rows,
                "counts": {"objects": len(sim10), "views": len(sim10), "grasps_evaluated": 1}, "latency_median_s": 0.1}

    results = {"config": {"ks": [10]}, "planners": {"antipodal": planner([0.5, 0.5, 1.0, 0.0]),
                                                    "gpnet": planner([1.0, 1.0, 1.0, 0.5])}}
    table = markdown_table(results)
    assert "Paired differences against antipodal" in table
    assert "| gpnet | – | – | +0.375 [" in table                 # (0.5 + 0.5 + 0 + 0.5) / 4
    del results["planners"]["antipodal"]
    assert "Paired" not in markdown_table(results)


@pytest.mark.slow
def test_a_planners_figures_do_not_depend_on_the_planners_beside_it(tmp_path):
    """gpnet eval with gpnet and antipodal gives antipodal the trials it gets alone. With one
    trial world per object shared by the planners it did not: on these four validation
    objects (random_urdfs 300-305, 4 views) a trial of antipodal's on 305 flipped after GPNet's
    trials had run in the same world."""
    from gpnet_ros.eval.harness import EvalConfig, evaluate, file_objects
    from gpnet_ros.planning.registry import available_planners

    specs = [f"pybullet_data/random_urdfs/{i}/{i}.urdf" for i in (300, 302, 303, 305)]
    objects = file_objects(specs, tmp_path, views=4, seed=0)
    registry = available_planners()
    config = EvalConfig(views_per_object=4)
    both = evaluate({"gpnet": registry["gpnet"](), "antipodal": registry["antipodal"]()}, objects, config,
                    progress=False)
    alone = evaluate({"antipodal": registry["antipodal"]()}, objects, config, progress=False)
    a, b = both["planners"]["antipodal"]["per_object"], alone["planners"]["antipodal"]["per_object"]
    assert a.keys() == b.keys() == {"300", "302", "303", "305"}
    assert all(a[k]["sim_success"] == b[k]["sim_success"] for k in a)
