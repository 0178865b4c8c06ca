"""The markerless hand-eye calibration (gpnet_ros.calibration.hand_eye) in the simulated cell:
the arm shows the gripper to a D435 whose pose the robot believes 10 mm / 1 deg off; the
calibration must find the real pose and the depth scale, and refuse what it cannot do."""
from dataclasses import replace

import numpy as np
import pytest

from gpnet_ros.calibration.calibration_file import read_calibration, write_calibration
from gpnet_ros.calibration.hand_eye import (
    CALIBRATION_POSES,
    GripperObservation,
    HandEyeResult,
    box_surface_points,
    calibrate_hand_eye,
    gripper_model,
    pose_error,
    tcp_target,
)
from gpnet_ros.eval.cell_calibration import calibrate_cell
from gpnet_ros.gripper.spec import GripperSpec
from gpnet_ros.sim.depth_camera import HandEyeError, camera_model
from gpnet_ros.sim.robot_world import CellConfig, RobotCell


@pytest.fixture(scope="module")
def d435_cell(tmp_path_factory):
    config = replace(CellConfig(), camera_model=camera_model("d435"), hand_eye_error=HandEyeError(0.01, 1.0, seed=0))
    with RobotCell(config, cache_dir=tmp_path_factory.mktemp("cell")) as cell:
        yield cell


def test_model_points_lie_on_the_gripper_boxes():
    spec = GripperSpec()
    pts = box_surface_points(np.zeros(3), np.array([0.02, 0.04, 0.06]), 0.002)
    assert np.allclose(np.abs(pts).max(axis=0), [0.01, 0.02, 0.03])
    model = gripper_model(spec, 0.05)
    assert model[:, 2].min() == pytest.approx(-spec.tcp_depth, abs=1e-9)
    assert model[:, 0].max() == pytest.approx(max(spec.palm_size[0] / 2, 0.025 + spec.pad_thickness), abs=1e-9)


@pytest.mark.slow
def test_calibration_from_10mm_1deg_under_d435_is_within_1mm_and_a_tenth_of_a_degree(d435_cell, tmp_path):
    real = d435_cell.config.true_camera_pose()
    assert pose_error(d435_cell.camera_belief.T_world_camera, real)[0] > 0.009
    run = calibrate_cell(d435_cell, seed=0)
    assert run.result.ok, run.result.reason
    t, r = pose_error(run.result.T_base_camera, real)
    assert t <= 0.001 and r <= 0.1, (t, r)
    truth = 1.0 / (1.0 + d435_cell.config.camera_model.scale_error)     # the D435's -1.9 % depth scale
    assert abs(run.result.depth_scale - truth) < 0.002
    # simulated seconds of the tour (the "under 60 s simulated"): fixed by the planned
    # trajectories and the seed, not by this machine's speed; wall time is gpnet bench's business
    assert run.sim_time_s < 60.0 and not run.unreachable
    # written and read back as it was solved
    path = write_calibration(tmp_path / "hand_eye.yaml", run.result, "world", "camera_depth_optical_frame")
    back = read_calibration(path)
    assert np.allclose(back.T_parent_child, run.result.T_base_camera, atol=1e-9)
    assert back.depth_scale == pytest.approx(run.result.depth_scale) and back.parent_frame == "world"


def test_refusals_keep_the_previous_calibration(d435_cell, tmp_path):
    previous = tmp_path / "hand_eye.yaml"
    good = HandEyeResult(True, T_base_camera=np.eye(4), depth_scale=1.0, rms=0.001, pose_rms=[0.001], points=[500])
    write_calibration(previous, good, "world", "camera")
    before = previous.read_text()
    belief = d435_cell.camera_belief
    # one pose only
    one = calibrate_cell(d435_cell, poses=CALIBRATION_POSES[:1])
    assert not one.result.ok and "1 pose(s)" in one.result.reason
    assert one.belief(belief) is belief
    # the gripper out of the camera's view (behind the arm's base, far from the table)
    away = (((-0.45, 0.35, 0.30), (0.0, 0.0, 0.0)), ((-0.35, 0.45, 0.35), (30.0, 0.0, 0.0)),
            ((-0.45, 0.45, 0.25), (0.0, 30.0, 45.0)))
    unseen = calibrate_cell(d435_cell, poses=away)
    assert not unseen.result.ok and "not seen" in unseen.result.reason, unseen.result.reason
    for run in (one, unseen):
        with pytest.raises(ValueError, match="refused"):
            write_calibration(previous, run.result, "world", "camera")
    assert previous.read_text() == before
    # the same pose shown three times is degenerate
    T = tcp_target(*CALIBRATION_POSES[0])
    same = [GripperObservation(T, 0.085, np.zeros((0, 3)))] * 3
    degenerate = calibrate_hand_eye(same, belief.T_world_camera)
    assert not degenerate.ok and "degenerate" in degenerate.reason


def test_a_malformed_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("translation: [1, 2]\n")
    with pytest.raises(ValueError, match="not a hand-eye calibration file"):
        read_calibration(bad)


@pytest.mark.slow
def test_a_camera_whose_depth_changes_per_image_is_refused(tmp_path):
    """``dex``'s per-image depth scale (about 3 %) moves the gripper by a centimetre from one
    image to the next: no single camera pose fits, and the calibration must say so."""
    config = replace(CellConfig(), camera_model=camera_model("dex"), hand_eye_error=HandEyeError(0.01, 1.0, seed=2))
    with RobotCell(config, cache_dir=tmp_path) as cell:
        run = calibrate_cell(cell, seed=2)
    assert not run.result.ok
    assert "disagree" in run.result.reason or "residual" in run.result.reason, run.result.reason
