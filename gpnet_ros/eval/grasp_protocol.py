"""The paper's robot protocol in simulation (ROS-free, one process): for each object, trials of
scene reset at a random pose -> camera cloud -> segmentation -> planner -> the most confident
grasp with a motion plan executed -> judged: success when the object rose at least
``success_height`` during the lift and is still held after the arm is back at its start.

The ROS node graph (sim_robot, segmentation_node, grasp_server, ur5_executor, grasp_trial) runs
the same steps across processes; this module is its in-process twin for tests and quick runs.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from gpnet_ros.core.grasp_geometry import GraspPoses
from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.planning.registry import PlanRequest, plan_grasps
from gpnet_ros.segmentation.tabletop import segment_tabletop
from gpnet_ros.sim.robot_world import RobotCell
from gpnet_ros.sim.trial import TrialConfig, run_trials
from gpnet_ros.sim.world import StablePose, TrialWorld
from gpnet_ros.trajectories.grasp_execution import MISSED, ExecutionConfig, GraspExecutor

DEFAULT_EXEC_CONFIG = ExecutionConfig(lift_height=0.32)


@dataclass
class TrialRecord:
    object_name: str
    trial: int
    seed: int
    success: bool
    reason: str
    grasp_index: int = -1
    candidates: int = 0
    lift_height: float = 0.0
    object_held: bool = False
    skipped: int = 0
    planning_s: float = 0.0
    execution_s: float = 0.0
    sim_time_s: float = 0.0
    grasp_camera: list = field(default_factory=list)   # executed grasp, camera frame, 4x4 rows
    label_trial: str = ""   # the executed grasp replayed in the label trial (TrialLabel name; "" not replayed)
    attempts: int = 1       # 1 + the retries after misses found before the lift
    retry_success: bool = False   # success at the first attempt or at a retry

    def to_dict(self) -> dict:
        return asdict(self)


def camera_to_base(cell: RobotCell) -> np.ndarray:
    """T_base_camera of the cell (static)."""
    return np.linalg.inv(cell.config.T_world_base) @ cell.config.camera.matrix()


def run_trial(cell: RobotCell, model, planner, trial: int, seed: int, success_height: float = 0.30,
              exec_config: ExecutionConfig = DEFAULT_EXEC_CONFIG, max_grasps: int = 20,
              depth_noise_std: float = 0.001, label_world: TrialWorld | None = None,
              retries: int = 0) -> tuple[TrialRecord, np.ndarray]:
    """One trial; returns the record and the camera cloud (for pictures). ``label_world``: a
    second world in which the executed grasp is replayed in the label trial (the free gripper of
    the dataset's labels and of ``gpnet eval``) on the object at the same rest pose; its
    outcome goes to ``label_trial``. ``retries``: after a miss found before the lift (the
    fingers closed on nothing; the arm is back at the start), a fresh cloud, a new plan and
    another attempt, up to this many times. The record is the first attempt's (``success`` is
    first-attempt success); ``attempts`` and ``retry_success`` tell what the retries did."""
    T_wm0 = cell.reset_scene(model, seed)
    z0 = float(T_wm0[2, 3])
    rng = np.random.default_rng(seed)
    rec, cloud, width = _attempt(cell, model, planner, trial, seed, rng, z0, success_height,
                                 exec_config, max_grasps, depth_noise_std)
    if label_world is not None and rec.grasp_camera:
        T_wg = cell.config.camera.matrix() @ np.asarray(rec.grasp_camera)
        rec.label_trial = label_trial(label_world, model, T_wm0, T_wg, width)
    rec.retry_success, missed = rec.success, rec.reason.startswith(MISSED)
    while missed and rec.attempts <= retries:
        again, _, _ = _attempt(cell, model, planner, trial, seed + rec.attempts, rng, z0,
                               success_height, exec_config, max_grasps, depth_noise_std)
        rec.attempts += 1
        rec.retry_success, missed = again.success, again.reason.startswith(MISSED)
    return rec, cloud


def _attempt(cell: RobotCell, model, planner, trial: int, seed: int, rng: np.random.Generator, z0: float,
             success_height: float, exec_config: ExecutionConfig, max_grasps: int,
             depth_noise_std: float) -> tuple[TrialRecord, np.ndarray, float]:
    """Cloud -> segmentation -> plan -> execution of the object as it lies now (its origin rested
    at height ``z0``); (record, cloud, width of the executed grasp)."""
    cloud = cell.render_cloud(depth_noise_std, rng)
    rec = TrialRecord(model.name, trial, seed, False, "")
    t0 = time.perf_counter()
    seg = segment_tabletop(cloud)
    if not seg.ok:
        rec.reason = f"segmentation: {seg.reason}"
        return rec, cloud, 0.0
    result = plan_grasps(planner, PlanRequest(points=seg.object_points, table_plane=seg.plane, max_grasps=max_grasps,
                                              frame="camera", seed=seed, viewpoint=np.zeros(3)))
    rec.planning_s = time.perf_counter() - t0
    grasps = result.grasps
    rec.candidates = len(grasps)
    if len(grasps) == 0:
        rec.reason = f"planner: {result.message}"
        return rec, cloud, 0.0
    T_bc = camera_to_base(cell)
    cands = [(T_bc @ M, float(w)) for M, w in zip(grasps.poses.matrices(), grasps.poses.widths, strict=True)]
    lift = {"max": 0.0}

    def measure() -> float:
        return float(cell.object_pose()[2, 3] - z0)

    def follow(traj, should_stop=None):
        def on_sample(_k):
            lift["max"] = max(lift["max"], measure())
        return cell.follow(traj, should_stop, on_sample)

    executor = GraspExecutor(CellRobot(cell, follow), exec_config)
    t1, sim0 = time.perf_counter(), cell.sim_time
    res = executor.execute(cands, measure)
    rec.execution_s, rec.sim_time_s = time.perf_counter() - t1, cell.sim_time - sim0
    rec.grasp_index, rec.skipped, rec.object_held = res.grasp_index, len(res.skipped), res.object_held
    rec.lift_height = lift["max"]
    width = 0.0
    if res.grasp_index >= 0:
        rec.grasp_camera = grasps.poses.matrices()[res.grasp_index].tolist()
        width = float(grasps.poses.widths[res.grasp_index])
    rec.success = bool(res.success and rec.lift_height >= success_height)
    rec.reason = res.reason or ("" if rec.success else f"object rose only {rec.lift_height:.3f} m")
    return rec, cloud, width


def label_trial(world: TrialWorld, model, T_world_model: np.ndarray, T_world_grasp: np.ndarray, width: float,
                config: TrialConfig | None = None) -> str:
    """The label trial's verdict (TrialLabel name) on one grasp (world frame, the cell's: table
    at z = 0) with ``model`` resting at ``T_world_model``: by default the settings ``gpnet eval``
    scores predictions with (TrialConfig.for_predictions)."""
    stable = StablePose.from_model_pose(model.name, T_world_model)
    world.load_object(model)
    world.set_object_pose(T_world_model)
    T_og = np.linalg.inv(stable.T_world_object) @ T_world_grasp
    poses = GraspPoses(T_og[None, :3, 3], T_og[None, :3, :3], np.array([width]))
    label = run_trials(world, stable, poses, config or TrialConfig.for_predictions()).labels[0]
    return TrialLabel(int(label)).name


class CellRobot:
    """The cell as the executor's Robot, with the trial's lift monitor in ``follow``."""

    def __init__(self, cell: RobotCell, follow) -> None:
        self.cell, self.follow = cell, follow

    def joint_positions(self) -> np.ndarray:
        return self.cell.joint_positions()

    def set_gripper(self, width: float, force: float | None = None) -> float:
        return self.cell.set_gripper(width, force)

    def holding(self) -> bool:
        return self.cell.holding()
