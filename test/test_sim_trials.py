"""Physics trials in PyBullet: gripper, world, settle and grasp labels (real simulation)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import trimesh

from gpnet_ros.core.grasp_frame import GraspPoses, contacts_to_pose
from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.gripper.spec import LEFT_FINGER_LINK, RIGHT_FINGER_LINK, GripperSpec
from gpnet_ros.objects.model import ObjectModel
from gpnet_ros.sim.trial import TrialConfig, run_trials
from gpnet_ros.sim.world import StablePose, TrialWorld

BOX = (0.05, 0.05, 0.08)


# --------------------------------------------------------------------------
# Test objects (written as .obj into a temp folder)
# --------------------------------------------------------------------------
def _model(path: Path, name: str, mesh: trimesh.Trimesh, parts, mass: float,
           friction: float, category: str) -> ObjectModel:
    mesh_path = path / f"{name}.obj"
    mesh.export(mesh_path)
    part_paths = []
    for k, part in enumerate(parts):
        part_path = path / f"{name}_part{k}.obj"
        part.export(part_path)
        part_paths.append(part_path)
    return ObjectModel(name=name, category=category, mesh_path=mesh_path,
                       collision_paths=tuple(part_paths) or (mesh_path,), mass=mass,
                       friction=friction, extents=tuple(float(e) for e in mesh.extents),
                       seed=0, source="procedural")


def box_model(path: Path, name="box", mass=0.1, friction=0.5) -> ObjectModel:
    return _model(path, name, trimesh.creation.box(extents=BOX), [], mass, friction, "cuboid")


def cylinder_model(path: Path) -> ObjectModel:
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    return _model(path, "cylinder", mesh, [], 0.15, 0.5, "cylinder")


def ring_model(path: Path, r0=0.03, r1=0.04, h=0.08, nseg=12) -> ObjectModel:
    """Hollow cylinder (concave); collision parts are 12 convex wall sectors."""
    mesh = trimesh.creation.annulus(r_min=r0, r_max=r1, height=h, sections=48)
    mesh.apply_translation(-mesh.center_mass)
    parts = []
    for k in range(nseg):
        ang = np.linspace(2 * np.pi * k / nseg, 2 * np.pi * (k + 1) / nseg, 4)
        pts = [(r * np.cos(a), r * np.sin(a), z) for r in (r0, r1) for a in ang
               for z in (-h / 2, h / 2)]
        parts.append(trimesh.convex.convex_hull(np.array(pts)))
    return _model(path, "ring", mesh, parts, 0.2, 0.5, "mug")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim_models")
    return {
        "box": box_model(d),
        "heavy_slippery_box": box_model(d, "heavy_slippery_box", mass=1.0, friction=0.05),
        "heavy_box": box_model(d, "heavy_box", mass=1.0, friction=0.5),
        "box_mu0.1": box_model(d, "box_mu0.1", mass=1.0, friction=0.1),
        "box_mu0.2": box_model(d, "box_mu0.2", mass=1.0, friction=0.2),
        "cylinder": cylinder_model(d),
        "ring": ring_model(d),
    }


@pytest.fixture(scope="module")
def world():
    with TrialWorld() as w:
        yield w


# --------------------------------------------------------------------------
# Grasp helpers (OBJECT frame)
# --------------------------------------------------------------------------
def _grasps(centres, rotations, widths) -> GraspPoses:
    return GraspPoses(np.atleast_2d(centres), np.reshape(rotations, (-1, 3, 3)),
                      np.atleast_1d(widths))


def top_down_box_grasp(sp: StablePose, width: float = 0.05, dz: float = 0.0):
    """Top-down grasp centred on the resting box, closing across a horizontal
    0.05 m side, pads 2 cm below the top face (+ dz)."""
    R_om = sp.T_object_model[:3, :3]
    vertical = int(np.argmax(np.abs(R_om[2])))
    side = next(k for k in range(3) if k != vertical and BOX[k] == 0.05)
    x = R_om[:, side].copy()
    x[2] = 0.0
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, -1.0])
    R = np.stack([x, np.cross(z, x), z], axis=1)
    top = sp.T_object_model[2, 3] + BOX[vertical] / 2
    centre = np.array([sp.T_object_model[0, 3], sp.T_object_model[1, 3], top - 0.02 + dz])
    return centre, R, width


def sample_antipodal(model: ObjectModel, sp: StablePose, n: int, seed: int):
    """Antipodal grasps on the resting mesh (OBJECT frame): c1 on the surface,
    c2 where a ray from c1 into the friction cone leaves the object; random
    pitch about the closing axis within +-60 deg of top-down; only grasps
    approaching from above with both contacts >= 15 mm above the table."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.load(str(model.mesh_path), force="mesh")
    mesh.apply_transform(sp.T_object_model)
    half_cone = np.arctan(model.friction)
    tri = mesh.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pts, face = trimesh.sample.sample_surface(mesh, 40 * n, seed=seed)
    nrm = mesh.face_normals[face]
    rnd = rng.normal(size=pts.shape)
    perp = rnd - (rnd * nrm).sum(1, keepdims=True) * nrm
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    ang = rng.uniform(0.0, 0.8 * half_cone, len(pts))[:, None]
    d = -nrm * np.cos(ang) + perp * np.sin(ang)
    o = pts + 1e-5 * d
    # Moller-Trumbore, all rays against all triangles (small meshes only).
    h = np.cross(d[:, None], e2[None])
    a = (h * e1[None]).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = 1.0 / a
        s = o[:, None] - v0[None]
        u = f * (s * h).sum(-1)
        q = np.cross(s, e1[None])
        v = f * (q * d[:, None]).sum(-1)
        t = f * (q * e2[None]).sum(-1)
    ok = (np.abs(a) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
    t = np.where(ok, t, np.inf)
    hit = t.argmin(1)
    dist = t[np.arange(len(o)), hit]
    c2 = o + np.where(np.isfinite(dist), dist, 0.0)[:, None] * d
    exit_cos = (d * mesh.face_normals[hit]).sum(1)
    keep = (np.isfinite(dist) & (dist > 0.005) & (dist < 0.085)
            & (exit_cos > np.cos(half_cone)) & (np.minimum(pts[:, 2], c2[:, 2]) > 0.015))
    c1, c2 = pts[keep], c2[keep]
    poses = contacts_to_pose(c1, c2, rng.uniform(-np.pi / 3, np.pi / 3, len(c1)))
    above = poses.rotations[:, 2, 2] < -0.3
    idx = np.nonzero(above)[0][:n]
    assert len(idx) == n, "sampler produced too few grasps"
    return poses.subset(idx), c1[idx], c2[idx]


# --------------------------------------------------------------------------
# Gripper
# --------------------------------------------------------------------------
def test_gripper_urdf_geometry(tmp_path):
    spec = GripperSpec()
    path = spec.write_urdf(tmp_path)
    assert path.exists() and spec.write_urdf(tmp_path) == path
    cid = p.connect(p.DIRECT)
    try:
        gid = p.loadURDF(str(path), basePosition=(0, 0, 1), physicsClientId=cid)
        assert p.getNumJoints(gid, physicsClientId=cid) == 2
        for link in (LEFT_FINGER_LINK, RIGHT_FINGER_LINK):
            info = p.getJointInfo(gid, link, physicsClientId=cid)
            assert info[2] == p.JOINT_PRISMATIC
            assert info[8] == 0.0 and info[9] == pytest.approx(spec.max_width / 2)
            p.resetJointState(gid, link, 0.03, physicsClientId=cid)
        # Base pose reported by PyBullet is the TCP frame (inertial frame at origin).
        pos, _ = p.getBasePositionAndOrientation(gid, physicsClientId=cid)
        assert np.allclose(pos, (0, 0, 1))
        lo_l, hi_l = (np.array(v) for v in p.getAABB(gid, LEFT_FINGER_LINK, physicsClientId=cid))
        lo_r, hi_r = (np.array(v) for v in p.getAABB(gid, RIGHT_FINGER_LINK, physicsClientId=cid))
        # Inner pad faces at x = -/+ q (AABBs carry a small margin).
        assert hi_l[0] == pytest.approx(-0.03, abs=0.003)
        assert lo_r[0] == pytest.approx(0.03, abs=0.003)
        # Pads reach the TCP plane + pad_length/2 along the approach (+z).
        assert hi_r[2] - 1.0 == pytest.approx(spec.pad_length / 2, abs=0.003)
        lo_palm, _ = p.getAABB(gid, -1, physicsClientId=cid)
        assert lo_palm[2] - 1.0 == pytest.approx(-spec.tcp_depth, abs=0.003)
    finally:
        p.disconnect(cid)
    assert spec.T_tcp_flange()[2, 3] == pytest.approx(-0.14)


# --------------------------------------------------------------------------
# Settle
# --------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 4])
def test_settle_box_rests_on_a_face(world, models, seed):
    sp = world.settle(models["box"], seed)
    assert sp.settled
    R = sp.T_world_model[:3, :3]
    vertical = int(np.argmax(np.abs(R[2])))
    tilt = np.degrees(np.arccos(min(1.0, abs(R[2, vertical]))))
    assert tilt < 3.0
    assert sp.T_world_model[2, 3] == pytest.approx(BOX[vertical] / 2, abs=0.002)
    # Object frame: under the centre of mass, axes parallel to the world.
    assert np.allclose(sp.T_world_object[:3, :3], np.eye(3))
    assert np.allclose(sp.T_world_object[:2, 3], sp.T_world_model[:2, 3])
    assert sp.T_world_object[2, 3] == 0.0
    assert np.allclose(sp.T_world_object @ sp.T_object_model, sp.T_world_model)


def test_settle_is_deterministic(world, models):
    a = world.settle(models["box"], 7)
    world.settle(models["cylinder"], 3)  # something else in between
    b = world.settle(models["box"], 7)
    with TrialWorld() as other:
        c = other.settle(models["box"], 7)
    assert np.allclose(a.T_world_model, b.T_world_model, atol=1e-9)
    assert np.allclose(a.T_world_model, c.T_world_model, atol=1e-9)
    d = world.settle(models["box"], 8)
    assert not np.allclose(a.T_world_model, d.T_world_model, atol=1e-4)


# --------------------------------------------------------------------------
# Labels
# --------------------------------------------------------------------------
def test_labels_success_untouched_collision(world, models):
    sp = world.settle(models["box"], 0)
    c, R, w = top_down_box_grasp(sp)
    grasps = [
        (c, R, w),                                  # centred top-down: SUCCESS
        (c + [0, 0, 0.3], R, w),                    # mid-air: UNTOUCHED
        (c, R, 0.02),                               # opens to 0.04 < 0.05: COLLISION
    ]
    # Side approach (+x world), closing along world y, centre 5 mm above the
    # table and 0.2 m away from the object: pads and palm cut the table.
    side = np.stack([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]], axis=1)
    grasps.append((np.array([0.2, 0.2, 0.005]), side, 0.05))
    # The same side grasp raised to 0.1 m touches nothing.
    grasps.append((np.array([0.2, 0.2, 0.1]), side, 0.05))
    g = _grasps(*(np.array(v) for v in zip(*grasps, strict=True)))
    res = run_trials(world, sp, g, TrialConfig())
    assert [TrialLabel(v) for v in res.labels] == [
        TrialLabel.SUCCESS, TrialLabel.UNTOUCHED, TrialLabel.COLLISION,
        TrialLabel.COLLISION, TrialLabel.UNTOUCHED]
    assert res.labels.dtype == np.uint8
    assert res.closed_widths[0] == pytest.approx(0.05, abs=0.004)
    assert np.isnan(res.closed_widths[2])
    # Mean pad contacts of the success lie on the two box faces, +-25 mm from the centre.
    assert np.allclose(np.sort(np.linalg.norm(res.contacts[0, :, :2] - c[:2], axis=1)),
                       [0.025, 0.025], atol=0.004)
    assert res.trials_per_s == pytest.approx(len(res) / res.elapsed_s)  # the rate is defined, not bounded


def test_collision_tolerance_is_respected(world, models):
    sp = world.settle(models["box"], 0)
    c, R, _ = top_down_box_grasp(sp)
    # Opening 0.05 - 2 * 0.0005: pads touch the faces 0.5 mm deep, within 2 mm.
    ok = run_trials(world, sp, _grasps(c, R, 0.049 - 0.02), TrialConfig())
    assert ok.labels[0] != TrialLabel.COLLISION
    strict = replace(TrialConfig(), penetration_tolerance=0.0)
    bad = run_trials(world, sp, _grasps(c, R, 0.049 - 0.02), strict)
    assert bad.labels[0] == TrialLabel.COLLISION


def test_slippery_heavy_object_fails(world, models):
    """Coulomb at the cell's 40 N per finger: a 1 kg box (9.8 N) is held from a pad-object
    friction of 9.8 / (2 x 40) = 0.12 up. Dropped at 0.05 and 0.1 (4 and 8 N of grip), held at
    0.2 and 0.5 (16 and 40 N). (Squeezing with 400 N is not a usable check: in PyBullet a box
    that stiffly squeezed between two pads squirts out or not by chance, at any friction.)"""
    for name, held in (("heavy_slippery_box", False), ("box_mu0.1", False), ("box_mu0.2", True),
                       ("heavy_box", True)):
        sp = world.settle(models[name], 0)
        c, R, w = top_down_box_grasp(sp)
        label = run_trials(world, sp, _grasps(c, R, w), TrialConfig()).labels[0]
        assert label == (TrialLabel.SUCCESS if held else TrialLabel.FAILURE), name


def test_contacts_far_from_planned_are_untouched(world, models):
    sp = world.settle(models["box"], 0)
    c, R, w = top_down_box_grasp(sp)
    c1, c2 = c - R[:, 0] * w / 2, c + R[:, 0] * w / 2
    g = _grasps(np.stack([c, c]), np.stack([R, R]), [w, w])
    shifted = (np.stack([c1, c1 + R[:, 0] * 0.015]), np.stack([c2, c2 + R[:, 0] * 0.015]))
    res = run_trials(world, sp, g, TrialConfig(), contacts=shifted)
    assert [TrialLabel(v) for v in res.labels] == [TrialLabel.SUCCESS, TrialLabel.UNTOUCHED]
    # Swapped contacts are the same grasp (180 deg about z).
    res = run_trials(world, sp, _grasps(c, R, w), TrialConfig(),
                     contacts=(c2[None], c1[None]))
    assert res.labels[0] == TrialLabel.SUCCESS


def test_prediction_config_skips_width_check(world, models):
    sp = world.settle(models["box"], 0)
    c, R, _ = top_down_box_grasp(sp)
    # A predicted width of 0.07 (wrong): the width check would reject it.
    assert run_trials(world, sp, _grasps(c, R, 0.07)).labels[0] == TrialLabel.UNTOUCHED
    res = run_trials(world, sp, _grasps(c, R, 0.07), TrialConfig.for_predictions())
    assert res.labels[0] == TrialLabel.SUCCESS


def test_concave_object_uses_its_convex_parts(world, models):
    sp = world.settle(models["ring"], 0)
    R_om = sp.T_object_model[:3, :3]
    assert abs(R_om[2, 2]) > 0.99, "ring should stand on its end for this seed"
    top = sp.T_object_model[2, 3] + 0.04
    z = np.array([0.0, 0.0, -1.0])
    x = np.array([1.0, 0.0, 0.0])
    R = np.stack([x, np.cross(z, x), z], axis=1)
    # Pinch the 10 mm wall at +x: the inner finger goes into the hole, which a
    # single convex hull of the whole ring would fill (-> COLLISION).
    centre = sp.T_object_model[:3, 3] * [1, 1, 0] + [0.035, 0.0, top - 0.02]
    res = run_trials(world, sp, _grasps(centre, R, 0.01), TrialConfig())
    assert res.labels[0] == TrialLabel.SUCCESS


def test_labels_do_not_depend_on_batch_order(world, models):
    sp = world.settle(models["cylinder"], 2)
    g, c1, c2 = sample_antipodal(models["cylinder"], sp, 8, seed=5)
    a = run_trials(world, sp, g, contacts=(c1, c2))
    order = np.arange(len(g))[::-1]
    b = run_trials(world, sp, g.subset(order), contacts=(c1[order], c2[order]))
    assert np.array_equal(a.labels[order], b.labels)
    assert np.allclose(a.closed_widths[order], b.closed_widths, equal_nan=True)


def test_fast_and_high_fidelity_agree(world, models):
    """The fast default settings reproduce the slow reference labels."""
    fast, slow = [], []
    for name, seed in (("box", 3), ("cylinder", 2)):
        sp = world.settle(models[name], seed)
        g, c1, c2 = sample_antipodal(models[name], sp, 20, seed=11)
        fast.append(run_trials(world, sp, g, TrialConfig(), contacts=(c1, c2)).labels)
        slow.append(run_trials(world, sp, g, TrialConfig.high_fidelity(),
                               contacts=(c1, c2)).labels)
    fast, slow = np.concatenate(fast), np.concatenate(slow)
    # A real comparison: the reference has both outcomes, mostly physics trials.
    assert np.sum(slow == TrialLabel.SUCCESS) >= 10
    assert np.sum(slow != TrialLabel.SUCCESS) >= 3
    assert np.mean(slow == TrialLabel.COLLISION) < 0.5
    agreement = np.mean(fast == slow)
    assert agreement >= 0.85, f"fast/slow agreement {agreement:.2f}"


@pytest.mark.slow
def test_a_trials_label_does_not_depend_on_the_trials_before_it(tmp_path):
    """Each of antipodal's grasps on one validation view gets in a sequence the label it gets
    alone in a fresh world. With ``p.restoreState`` alone (TRIAL_RESET 1) the last of these
    seven failed after the six before it and held alone: the contact cache of the trial before
    warm-started the next one."""
    from gpnet_ros.eval.harness import file_objects, simulate
    from gpnet_ros.planning.registry import PlanRequest, available_planners, plan_grasps

    (obj,) = file_objects(["pybullet_data/random_urdfs/305/305.urdf"], tmp_path, views=1, seed=3)
    grasps = plan_grasps(available_planners()["antipodal"](), PlanRequest(
        points=obj.views[0], table_height=0.0, max_grasps=50, frame="object", seed=303,
        viewpoint=obj.viewpoints[0])).grasps
    assert len(grasps) >= 5
    with TrialWorld() as w:
        w.load_object(obj.model)
        in_sequence = simulate(w, obj.stable, grasps)
    alone = []
    for j in range(len(grasps)):
        with TrialWorld() as w:
            w.load_object(obj.model)
            alone.append(simulate(w, obj.stable, grasps.subset(np.array([j])))[0])
    assert len(set(in_sequence.tolist())) > 1   # both outcomes: a test that can fail
    assert in_sequence.tolist() == alone
