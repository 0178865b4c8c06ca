"""The executor and the lift protocol in the PyBullet cell (real physics, real planners)."""
from __future__ import annotations

import numpy as np
import pytest

from gpnet_ros.eval.grasp_protocol import run_trial
from gpnet_ros.objects.procedural import generate_object
from gpnet_ros.planning.antipodal_planner import AntipodalPlanner
from gpnet_ros.trajectories.grasp_execution import GraspExecutor


@pytest.fixture(scope="module")
def can(tmp_path_factory):
    return generate_object("soda_can", 1, tmp_path_factory.mktemp("objects"))


def test_one_full_trial_lifts_the_object_and_returns(cell, can):
    rec, cloud = run_trial(cell, can, AntipodalPlanner(), 0, 0)
    assert rec.success, rec
    assert rec.rise >= 0.30 and rec.object_held
    assert np.allclose(cell.joint_positions(), cell.q_home, atol=0.02)   # back at the start
    # both times are recorded (their ratio is a speed: gpnet bench, not a test); the simulated
    # time is counted in whole control periods of the cell
    periods = rec.sim_time_s / cell.config.control_period
    assert periods >= 1 and periods == pytest.approx(round(periods), abs=1e-6)
    assert "execution_s" in rec.to_dict() and np.isfinite(rec.execution_s) and rec.execution_s != 0.0
    assert len(cloud) > 10000


def test_unreachable_grasps_fail_with_reasons(cell, can):
    cell.reset_scene(can, 0)
    far = np.eye(4)
    far[:3, 3] = (2.0, 0.0, 0.2)
    under = np.diag([1.0, 1.0, 1.0, 1.0])   # approach +z from below the table
    under[:3, 3] = (0.6, 0.0, 0.02)
    res = GraspExecutor(cell).execute([(far, 0.05), (under, 0.05)])
    assert not res.success and res.grasp_index == -1 and "no candidate" in res.reason
    assert [i for i, _ in res.skipped] == [0, 1] and all("IK" in why for _, why in res.skipped)
    assert np.allclose(cell.joint_positions(), cell.q_home, atol=0.02)     # never moved


def test_cancel_mid_motion_stops_smoothly(cell, can, monkeypatch):
    """A cancel mid-motion brakes with one Ruckig stop from the moving state (within the joint
    limits, ending at rest) and leaves the arm at rest part-way."""
    from gpnet_ros.sim import robot_world

    brakes = []
    plan_stop = robot_world.plan_stop
    monkeypatch.setattr(robot_world, "plan_stop", lambda *a, **k: brakes.append(plan_stop(*a, **k)) or brakes[-1])
    cell.reset_scene(can, 0)
    T = cell.tcp_pose()
    T_base = np.linalg.inv(cell.config.T_world_base) @ T
    T_base[:3, 3] += (0.25, -0.25, -0.3)   # a reachable pose a long move away
    execu = GraspExecutor(cell)
    calls = {"n": 0}
    follow = cell.follow

    def follow_and_cancel(traj, should_stop=None):
        def stop():
            calls["n"] += 1
            if calls["n"] == 40:
                execu.cancel()
            return should_stop() if should_stop else False
        return follow(traj, stop)

    cell.follow = follow_and_cancel
    try:
        res = execu.execute([(T_base, 0.05)])
    finally:
        del cell.follow
    assert res.cancelled and res.reason == "cancelled" and not res.success
    assert len(brakes) == 1
    brake, limits = brakes[0], cell.config.limits
    assert np.abs(brake.velocities[0]).max() > 0.1                      # braking from motion
    assert np.allclose(brake.velocities[-1], 0.0, atol=1e-9)
    assert np.all(np.abs(brake.velocities) <= np.asarray(limits.velocity) + 1e-6)
    assert np.all(np.abs(brake.accelerations) <= np.asarray(limits.acceleration) + 1e-6)
    cell.settle_arm(20)
    assert np.abs(cell.joint_velocities()).max() < 0.05                    # at rest
    assert np.abs(cell.joint_positions() - cell.q_home).max() > 0.05       # stopped part-way


@pytest.mark.slow
def test_protocol_command_writes_the_table(tmp_path, capsys):
    import json

    from gpnet_ros.cli.main import main

    out = tmp_path / "proto"
    assert main(["protocol", "--object", "soda_can:1001", "--trials", "2", "--planner", "antipodal",
                 "--planner", "random", "--label-replay", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert [len(data["trials"][p]) for p in ("antipodal", "random")] == [2, 2]
    assert data["summary"]["antipodal"]["successes"] == 2          # the baseline lifts the can
    # ... and the label trial, replaying the executed grasps on the same rest pose, agrees
    assert [r["label_trial"] for r in data["trials"]["antipodal"]] == ["SUCCESS", "SUCCESS"]
    assert "| antipodal | agreement | 2 | 2/2 (100%) |" in (out / "results.md").read_text()
    assert data["summary"]["random"]["successes"] == 0
    assert (out / "results_antipodal.png").stat().st_size > 1000
    assert "| soda_can_1001 | 2/2 | 0/2 |" in (out / "results.md").read_text()
    assert main(["protocol", "--object", "nosuch:1", "--out", str(out)]) == 2
    assert main(["protocol", "--planner", "nosuch", "--out", str(out)]) == 2
    assert "unknown planner" in capsys.readouterr().out


@pytest.mark.slow
def test_the_protocol_keeps_the_calibration_it_ran_at_the_start(tmp_path):
    """With a hand-eye error the protocol calibrates once (the default) and writes the
    calibration's answer into results.json and results.md; without one, none is written."""
    import json

    from gpnet_ros.cli.main import main

    out = tmp_path / "proto"
    assert main(["protocol", "--object", "soda_can:1001", "--trials", "1", "--planner", "antipodal",
                 "--camera", "d435", "--extrinsic-error", "0.01,1", "--out", str(out)]) == 0
    answer = json.loads((out / "results.json").read_text())["calibration"]
    assert answer.startswith("calibrated from 6 poses") and "depth scale" in answer
    assert f"Hand-eye calibration at the start: {answer}" in (out / "results.md").read_text()
    assert main(["protocol", "--object", "soda_can:1001", "--trials", "1", "--planner", "antipodal",
                 "--out", str(tmp_path / "plain")]) == 0
    assert "calibration" not in json.loads((tmp_path / "plain" / "results.json").read_text())


def test_pad_torsion_is_a_switch_of_the_protocol_and_clutter_commands(tmp_path):
    """--pad-torsion gives the cell's pads pad_spinning_friction() (default 0), says so in the
    protocol's results.md, and the clutter command takes it too."""
    import argparse

    from gpnet_ros.cli.main import build_parser, main
    from gpnet_ros.cli.protocol_cmd import cell_config
    from gpnet_ros.sim.robot_world import pad_spinning_friction

    assert cell_config(argparse.Namespace()).pad_spinning_friction == 0.0
    assert cell_config(argparse.Namespace(pad_torsion=True)).pad_spinning_friction == pad_spinning_friction()
    out = tmp_path / "proto"
    assert main(["protocol", "--object", "soda_can:1001", "--trials", "1", "--planner", "antipodal",
                 "--pad-torsion", "--out", str(out)]) == 0
    assert "pads' torsional friction 3.86 mm" in (out / "results.md").read_text()
    for command in ("protocol", "clutter"):
        args = build_parser().parse_args([command, "--pad-torsion"])
        assert cell_config(args).pad_spinning_friction == pad_spinning_friction()
        assert cell_config(build_parser().parse_args([command])).pad_spinning_friction == 0.0
        assert cell_config(build_parser().parse_args([command, "--coupled-fingers"])).coupled_fingers
        assert not cell_config(build_parser().parse_args([command])).coupled_fingers
        assert cell_config(build_parser().parse_args([command])).torque_squeeze
        assert not cell_config(build_parser().parse_args([command, "--position-squeeze"])).torque_squeeze


@pytest.mark.parametrize("move, words", [(3, "slipped out of the gripper during the lift"),
                                         (4, "dropped before the arm was back")])
def test_losing_the_object_is_named_by_phase(cell, can, move, words):
    """The object taken out of the closed gripper (as a slip would) at the start of the lift
    (3rd move) or of the return (4th move): the reason names the phase."""
    import pybullet as p

    follow, calls = cell.follow, {"n": 0}

    def follow_and_lose(traj, should_stop=None, on_sample=None):
        calls["n"] += 1
        if calls["n"] == move:
            p.resetBasePositionAndOrientation(cell.world.object_id, (2.0, 2.0, 0.05), (0, 0, 0, 1),
                                              physicsClientId=cell.client)
        return follow(traj, should_stop, on_sample)

    cell.follow = follow_and_lose
    try:
        rec, _ = run_trial(cell, can, AntipodalPlanner(), 0, 0)
    finally:
        del cell.follow
    assert calls["n"] >= move and not rec.success and words in rec.reason, rec


def test_eval_command_takes_objects_as_the_protocol_does(tmp_path, capsys):
    """gpnet eval --object: 'category:seed' like gpnet protocol; a spec that names nothing is a
    one-line error (exit 2), not a traceback."""
    import json

    from gpnet_ros.cli.main import main

    out = tmp_path / "eval"
    args = ["eval", "--planner", "random", "--views", "1", "--no-sim", "--out", str(out)]
    assert main(args + ["--object", "soda_can:1001"]) == 0
    assert set(json.loads((out / "results.json").read_text())["planners"]["random"]["by_category"]) == {"soda_can"}
    capsys.readouterr()
    assert main(args + ["--object", "teapot:3"]) == 2 and "unknown category 'teapot'" in capsys.readouterr().err
    assert main(args + ["--object", str(tmp_path / "missing.urdf")]) == 2
    assert "no such object file" in capsys.readouterr().err


def test_trial_picture_shows_the_colour_image_of_the_grasp(cell, can, tmp_path):
    """The per-trial panel gets the colour view at the grasp beside the depth view, cropped to the
    same window; without an image the panel has the depth view only."""
    import matplotlib.image as mpimg

    from gpnet_ros.eval.protocol_report import trial_grid, write_results_json

    cell.reset_scene(can, 0)
    cloud = cell.render_cloud()
    rgb = cell.render_colour()
    assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8 and rgb.std() > 10
    c = cell.config.intrinsics
    centre = np.median(cloud[np.linalg.norm(cloud - np.median(cloud, 0), axis=1) < 0.05], 0)
    G = np.eye(4)
    G[:3, 3] = centre
    marked = rgb.copy()
    u, v = int(c.fx * centre[0] / centre[2] + c.cx), int(c.fy * centre[1] / centre[2] + c.cy)
    marked[v - 6:v + 6, u - 6:u + 6] = (255, 0, 255)   # magenta: in no depth colour map, not in the scene
    base = {"object": "can", "trial": 0, "success": True, "cloud_camera": cloud, "grasp_camera": G.tolist(),
            "width": 0.066}
    with_image = dict(base, image_rgb=marked, image_k=[c.fx, c.fy, c.cx, c.cy])

    def magenta(png):
        img = mpimg.imread(png)[..., :3]
        return int(((img[..., 0] > 0.9) & (img[..., 1] < 0.15) & (img[..., 2] > 0.9)).sum())

    assert magenta(trial_grid([with_image], tmp_path / "a.png", "t")) > 50   # the mark, in the window
    assert magenta(trial_grid([base], tmp_path / "b.png", "t")) == 0
    # the arrays stay out of results.json
    write_results_json({"antipodal": [with_image]}, tmp_path)
    text = (tmp_path / "results.json").read_text()
    assert "image_rgb" not in text and "cloud_camera" not in text and '"width": 0.066' in text


@pytest.mark.parametrize("margin", [None, 0.01])
def test_the_gripper_opens_before_the_approach(cell, can, margin):
    """Fingers left closed (an earlier grasp) are opened before the approach: to the full stroke,
    or to the grasp's width plus open_margin; the grasp then succeeds."""
    from dataclasses import replace

    from gpnet_ros.eval.grasp_protocol import DEFAULT_EXEC_CONFIG, camera_to_base
    from gpnet_ros.planning.registry import PlanRequest, plan_grasps
    from gpnet_ros.segmentation.tabletop import segment_tabletop

    cell.reset_scene(can, 0)
    seg = segment_tabletop(cell.render_cloud())
    result = plan_grasps(AntipodalPlanner(), PlanRequest(points=seg.object_points, frame="camera",
                                                         table_plane=seg.plane, max_grasps=10))
    T_bc = camera_to_base(cell)
    cands = [(T_bc @ M, float(w)) for M, w in zip(result.grasps.poses.matrices(), result.grasps.widths, strict=True)]
    cell.reset_robot(cell.q_home, width=0.0)                 # closed
    widths, set_gripper = [], cell.set_gripper

    def record(width, force=None, **kw):
        widths.append(width)
        return set_gripper(width, force, **kw)

    cell.set_gripper = record
    try:
        res = GraspExecutor(cell, replace(DEFAULT_EXEC_CONFIG, open_margin=margin)).execute(cands)
    finally:
        del cell.set_gripper
    w = cands[res.grasp_index][1]
    full = cell.config.gripper.max_width
    assert widths[0] == pytest.approx(full if margin is None else min(full, w + margin))
    assert widths[1] == 0.0 and res.success, res


@pytest.mark.parametrize("straight", [True, False])
def test_approach_and_lift_follow_straight_tcp_lines(cell, can, straight):
    """With straight_lines (the default) the approach and the lift sent to the robot keep the
    TCP on the straight lines pre-grasp -> grasp -> lift (within 1 mm); joint-space moves
    (straight_lines False) swing the lift sideways by centimetres. Both lift the can."""
    from dataclasses import replace

    from gpnet_ros.eval.grasp_protocol import DEFAULT_EXEC_CONFIG
    from gpnet_ros.kinematics.ur5 import forward_kinematics, tcp_transform

    T_world = cell.reset_scene(can, 0)
    T = np.linalg.inv(cell.config.T_world_base) @ T_world
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])                  # from above, closing along base x
    T[2, 3] += 0.01
    sent, follow = [], cell.follow

    def record(traj, should_stop=None, on_sample=None):
        sent.append(traj)
        return follow(traj, should_stop, on_sample)

    cell.follow = record
    try:
        ex = GraspExecutor(cell, replace(DEFAULT_EXEC_CONFIG, straight_lines=straight))
        plan, why = ex.plan_grasp(0, T, 0.07, cell.joint_positions())
        assert (plan.lift_path is not None) == straight and (plan.approach_path is not None) == straight, why
        res = ex.execute([(T, 0.07)])
    finally:
        del cell.follow
    assert res.success, res
    T_tcp = tcp_transform(DEFAULT_EXEC_CONFIG.gripper.tcp_depth)

    def sideways(traj) -> float:   # the TCP's largest distance from the vertical through the grasp
        return max(np.linalg.norm((forward_kinematics(q) @ T_tcp)[:2, 3] - T[:2, 3]) for q in traj.positions)

    approach, lift = sent[1], sent[2]                        # home -> pre-grasp, approach, lift, return
    if straight:
        assert sideways(approach) < 1e-3 and sideways(lift) < 1e-3
    else:
        assert sideways(lift) > 5e-3


class _AboveFirst:
    """A planner whose first plan is the antipodal baseline's grasps 6 cm above the object (the
    fingers close on air), and the baseline's own after that."""

    name = "above_first"

    def __init__(self) -> None:
        self.base, self.calls = AntipodalPlanner(), 0

    def plan(self, points, rng, viewpoint=None):
        from gpnet_ros.core.grasp_frame import GraspPoses
        from gpnet_ros.core.grasp_set import GraspSet

        grasps = self.base.plan(points, rng, viewpoint)
        self.calls += 1
        if self.calls > 1:
            return grasps
        lifted = GraspPoses(grasps.centres + [0.0, 0.0, 0.06], grasps.rotations, grasps.widths)
        return GraspSet(lifted, grasps.scores, grasps.frame)


def test_a_miss_before_the_lift_is_retried_from_a_fresh_cloud(cell, can):
    """The fingers close on nothing: the record stays the first attempt's (a failure, the
    headline), the retry plans again from a new cloud and lifts the can; without retries
    nothing more happens."""
    rec, _ = run_trial(cell, can, _AboveFirst(), 0, 0, retries=2)
    assert not rec.success and rec.reason.startswith("gripper closed to"), rec
    assert rec.attempts == 2 and rec.retry_success
    rec, _ = run_trial(cell, can, _AboveFirst(), 0, 0)
    assert not rec.success and rec.attempts == 1 and not rec.retry_success


def test_the_cell_pads_resist_torsion_as_a_hertz_patch(cell, tmp_path):
    """pad_spinning_friction is (3 pi / 16) a of a Hertz patch (a = (3 F R / 4 E*)^(1/3)). A
    cell configured with it sets it on both finger links; the default cell's pads have none, as
    the label trial's (objects keep none of their own: Bullet then combines s_pad x mu_object)."""
    import dataclasses

    import pybullet as p

    from gpnet_ros.sim.robot_world import RobotCell, pad_spinning_friction

    a = (3 * 40.0 * 0.025 / (4 * 2.0e6 / 0.75)) ** (1 / 3)
    assert pad_spinning_friction() == pytest.approx(3 * np.pi / 16 * a) and 0.003 < a * 3 * np.pi / 16 < 0.005
    assert pad_spinning_friction(force=80.0) > pad_spinning_friction()   # a larger patch under more force

    def spinning(c):   # getDynamicsInfo: (mass, lateral, inertia, pos, orn, restitution, rolling, spinning, ...)
        return [p.getDynamicsInfo(c.robot, link, physicsClientId=c.client)[7] for link in c.finger_links]

    assert cell.config.pad_spinning_friction == 0.0 and spinning(cell) == [0.0, 0.0]
    config = dataclasses.replace(cell.config, pad_spinning_friction=pad_spinning_friction())
    with RobotCell(config, cache_dir=tmp_path) as torsion:
        assert spinning(torsion) == pytest.approx([pad_spinning_friction()] * 2)


def test_coupled_fingers_move_together_as_the_linkage_makes_them(cell, tmp_path):
    """With ``coupled_fingers`` a gear holds the two prismatic fingers equally far from the centre:
    the left one driven closed alone takes the right one along. The default cell's fingers are
    independent (the right one stays open)."""
    import dataclasses

    import pybullet as p

    from gpnet_ros.sim.robot_world import RobotCell

    def close_left_only(c) -> list[float]:
        c.reset_robot(c.q_home, width=c.config.gripper.max_width)
        left, right = c.finger_links
        p.setJointMotorControl2(c.robot, left, p.POSITION_CONTROL, targetPosition=0.01, force=40.0,
                                maxVelocity=0.1, physicsClientId=c.client)
        p.setJointMotorControl2(c.robot, right, p.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0,
                                physicsClientId=c.client)
        c.step(120)   # 1 s
        return [s[0] for s in p.getJointStates(c.robot, [left, right], physicsClientId=c.client)]

    try:
        q = close_left_only(cell)
        assert q[0] == pytest.approx(0.01, abs=1e-3) and q[1] > 0.04      # independent: right stays open
    finally:
        cell.reset_robot(cell.q_home)
    with RobotCell(dataclasses.replace(cell.config, coupled_fingers=True), cache_dir=tmp_path) as coupled:
        q = close_left_only(coupled)
        assert q == pytest.approx([0.01, 0.01], abs=1e-3)


def test_a_stalled_close_squeezes_with_the_grip_force_whatever_the_solver(cell, tmp_path):
    """A close that stalls on an object presses each pad with the grip force, exactly, at the
    label trial's 20 solver iterations as at the cell's 50 (the torque squeeze). The capped
    position motor (``torque_squeeze=False``) reaches it only as far as the solver converges.
    An opening command ends the squeeze; a close on nothing holds the fingers shut."""
    import dataclasses

    import pybullet as p

    from gpnet_ros.sim.robot_world import RobotCell
    from gpnet_ros.sim.world import pos_quat

    def pad_forces(c: RobotCell, box: int) -> list[float]:
        return [sum(pt[9] for pt in p.getContactPoints(c.robot, box, link, -1, physicsClientId=c.client))
                for link in c.finger_links]

    def squeeze(c: RobotCell, iterations: int) -> list[float]:
        c.reset_robot(c.q_home)
        pos, quat = pos_quat(c.tcp_pose())
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.03, 0.01, 0.01], physicsClientId=c.client)
        box = p.createMultiBody(0.0, shape, basePosition=pos, baseOrientation=quat, physicsClientId=c.client)
        try:
            c.world.set_physics(c.config.timestep, iterations)
            width = c.set_gripper(0.0, 40.0)
            c.step(60)
            assert width == pytest.approx(0.06, abs=2e-3)
            return pad_forces(c, box)
        finally:
            p.removeBody(box, physicsClientId=c.client)
            c.world.set_physics(c.config.timestep, c.config.solver_iterations)

    assert cell.config.torque_squeeze
    for iterations in (20, 50):
        assert squeeze(cell, iterations) == pytest.approx([40.0, 40.0], abs=1.0), iterations
    assert cell._squeeze == 40.0
    width, t0 = cell.gripper_width(), cell.sim_time
    assert cell.set_gripper(0.0, 30.0) == width and cell.sim_time == t0     # asked again: presses on at once
    assert cell._squeeze == 30.0
    assert cell.set_gripper(cell.config.gripper.max_width) == pytest.approx(cell.config.gripper.max_width, abs=1e-3)
    assert cell.set_gripper(0.0) == pytest.approx(0.0, abs=1e-3)        # nothing between the fingers
    assert cell._squeeze == 0.0
    cell.reset_robot(cell.q_home)
    position = dataclasses.replace(cell.config, torque_squeeze=False)
    with RobotCell(position, cache_dir=tmp_path) as old:
        assert min(squeeze(old, 20)) < 35.0      # what the torque squeeze is for
