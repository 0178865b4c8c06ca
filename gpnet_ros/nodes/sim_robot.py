"""sim_robot: the PyBullet robot cell (gpnet_ros.sim.robot_world) as a ROS 2 node.

One thread owns the physics and runs it continuously, paced at ``real_time_factor`` times real
time (0 = as fast as it goes); everything else reaches it through a command queue. Publishes:
  /clock              rosgraph_msgs/Clock (sim time; the other nodes may run on it)
  /joint_states       sensor_msgs/JointState (six arm joints + the two finger joints)
  /camera/points      sensor_msgs/PointCloud2 in camera_optical_frame (right after a reset and
                      every camera_period s of sim time; the robot is in the picture)
  /static_transforms  gpnet_msgs/TransformArray, latched: world -> base_link, world -> camera_optical_frame
Serves:
  ~/follow_trajectory gpnet_msgs/action/FollowTrajectory (one at a time; cancel = smooth Ruckig stop)
  ~/gripper           gpnet_msgs/srv/GripperCommand (width, force -> width, holding)
  ~/reset_scene       gpnet_msgs/srv/ResetScene (procedural category + seed, or a mesh/URDF path)
  ~/object_state      gpnet_msgs/srv/GetObjectState (for judging only, never for planning)
  ~/capture           std_srvs/srv/Trigger: publish a camera cloud now

Bad requests are answered with success = false and the reason, and change nothing (the scene,
the gripper): reset_scene with neither category nor path, an unknown category, a missing,
unsupported or corrupt file, a negative seed or pose_seed, a non-finite pose or one whose
quaternion is zero or not of unit norm (tolerance 0.01); gripper commands with a non-finite
width, a width beyond the 0.085 m stroke, or a force outside [0, 200] N. All parameters are
read at start-up, so they are read-only (a change at run time is refused with the reason).
"""
from __future__ import annotations

import queue
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from gpnet_msgs.action import FollowTrajectory
from gpnet_msgs.msg import TransformArray
from gpnet_msgs.srv import GetObjectState, GripperCommand, ResetScene
from gpnet_ros.core.request_checks import gripper_command_problem, pose_problem, seed_problem
from gpnet_ros.kinematics.ur5 import JOINT_NAMES
from gpnet_ros.nodes.node_runner import LATCHED, StartupError, run_node
from gpnet_ros.objects.loaders import load_object_spec, parse_object_spec
from gpnet_ros.ros.parameters import Param, declare_parameters
from gpnet_ros.ros.pointcloud2 import xyz_to_cloud
from gpnet_ros.ros.robot_messages import (
    TrajectoryFormatError,
    from_joint_trajectory,
    matrix_to_pose,
    pose_to_matrix,
    seconds_to_time,
    to_transform_array,
)
from gpnet_ros.sim.robot_world import CellConfig, RobotCell
from gpnet_ros.sim.scene_camera import CameraPose

FINGER_NAMES = ("left_finger_joint", "right_finger_joint")
CAMERA_FRAME = "camera_optical_frame"


class SimRobot(Node):
    def __init__(self) -> None:
        super().__init__("sim_robot")
        v = declare_parameters(self, [Param(*spec, read_only=True) for spec in (   # all read once at start-up
            ("real_time_factor", 10.0, "sim seconds per wall second (0 = unpaced)", (0.0, 1000.0)),
            ("camera_period", 2.0, "sim seconds between camera clouds (0 = only right after a reset)", (0.0, 600.0)),
            ("depth_noise", 0.001, "std of the depth noise, m", (0.0, 0.05)),
            ("joint_state_rate", 50.0, "joint state rate (sim Hz)", (1.0, 500.0)),
            ("camera.distance", 0.6, "camera distance", (0.1, 3.0)),
            ("camera.elevation_deg", 55.0, "camera elevation_deg", (5.0, 90.0)),
            ("camera.azimuth_deg", -90.0, "camera azimuth_deg", (-360.0, 360.0)),
            ("gui", False, "open the PyBullet window", None),
            ("object", "soda_can:0", "scene at start: 'category:seed' (procedural) or a mesh/URDF path (then: "
             "~/reset_scene)", None),
            ("cache_dir", "", "where objects and URDFs are written", None))])
        rtf, self._camera_period, self._noise = v["real_time_factor"], v["camera_period"], v["depth_noise"]
        self._state_period = 1.0 / v["joint_state_rate"]
        cam = [v[f"camera.{k}"] for k in ("distance", "elevation_deg", "azimuth_deg")]
        self._cache = Path(v["cache_dir"] or tempfile.mkdtemp(prefix="gpnet_sim_"))
        self._rtf = rtf
        self._rng = np.random.default_rng(0)
        config = CellConfig(camera=CameraPose(distance=cam[0], elevation_deg=cam[1], azimuth_deg=cam[2]))
        try:
            self.cell = RobotCell(config, cache_dir=self._cache, gui=bool(v["gui"]))
        except Exception as exc:
            raise StartupError(f"sim_robot: could not start the simulation: {exc}") from exc
        self._pub_clock = self.create_publisher(Clock, "/clock", 10)
        self._pub_joints = self.create_publisher(JointState, "joint_states", 10)
        self._pub_cloud = self.create_publisher(PointCloud2, "camera/points", qos_profile_sensor_data)
        self._pub_tf = self.create_publisher(TransformArray, "/static_transforms", LATCHED)
        self._pub_tf.publish(to_transform_array({("world", "base_link"): config.T_world_base,
                                                 ("world", CAMERA_FRAME): config.camera.matrix()},
                                                seconds_to_time(0.0)))
        self._commands: queue.Queue = queue.Queue()
        self._busy = threading.Lock()          # one trajectory at a time
        self._last_state = self._last_cloud = -1e9
        self._running = True
        self._models: dict = {}
        self.cell.on_step = self._after_step
        group = ReentrantCallbackGroup()
        self._action = ActionServer(self, FollowTrajectory, "~/follow_trajectory", self._execute_trajectory,
                                    goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT,
                                    callback_group=group)
        self.create_service(GripperCommand, "~/gripper", self._on_gripper, callback_group=group)
        self.create_service(ResetScene, "~/reset_scene", self._on_reset, callback_group=group)
        self.create_service(GetObjectState, "~/object_state", self._on_object_state, callback_group=group)
        self.create_service(Trigger, "~/capture", self._on_capture, callback_group=group)
        start = str(v["object"])
        ok, message = self._run(lambda: self._reset(*parse_object_spec(start), None, 0))
        if not ok:
            raise StartupError(f"sim_robot: could not load the start object '{start}': {message}")
        self._thread = threading.Thread(target=self._loop, name="sim_robot-physics", daemon=True)
        self._thread.start()
        self.get_logger().info(f"sim_robot up: real_time_factor {rtf:g}, camera every {self._camera_period:g} s, "
                               f"object {self.cell.world.object_name}")

    # -- physics thread --------------------------------------------------------------------
    def _loop(self) -> None:
        self._anchor = (time.monotonic(), self.cell.sim_time)
        while self._running and self.context.ok():
            try:
                fn, done = self._commands.get_nowait()
            except queue.Empty:
                self.cell.step()  # idle: hold the arm, let the world run
                continue
            try:
                done["value"] = fn()
            except Exception as exc:  # a failed command answers its caller, the loop goes on
                done["error"] = exc
            done["event"].set()

    def _pace(self) -> None:
        """Sleep so that sim time runs at most real_time_factor times wall time; after a stall
        (a reset, rendering) pacing restarts from now instead of racing to catch up."""
        if self._rtf <= 0 or not hasattr(self, "_anchor"):
            return
        wall0, sim0 = self._anchor
        ahead = wall0 + (self.cell.sim_time - sim0) / self._rtf - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -0.2:
            self._anchor = (time.monotonic(), self.cell.sim_time)

    def _after_step(self) -> None:
        if not self.context.ok():  # shutting down: nothing may be published any more
            self._running = False
            return
        t = self.cell.sim_time
        stamp = seconds_to_time(t)
        self._pub_clock.publish(Clock(clock=stamp))
        if t - self._last_state >= self._state_period - 1e-9:
            self._last_state = t
            self._publish_joints(stamp)
        if self._camera_period > 0 and t - self._last_cloud >= self._camera_period - 1e-9:
            self._publish_cloud()
        self._pace()

    def _publish_joints(self, stamp) -> None:
        import pybullet as p

        cell = self.cell
        idx = cell.arm_joints + list(cell.finger_links)
        states = p.getJointStates(cell.robot, idx, physicsClientId=cell.client)
        self._pub_joints.publish(JointState(header=Header(stamp=stamp), name=list(JOINT_NAMES) + list(FINGER_NAMES),
                                            position=[s[0] for s in states], velocity=[s[1] for s in states]))

    def _publish_cloud(self) -> None:
        self._last_cloud = self.cell.sim_time
        pts = self.cell.render_cloud(self._noise, self._rng)
        stamp = seconds_to_time(self.cell.sim_time)
        self._pub_cloud.publish(xyz_to_cloud(pts, Header(frame_id=CAMERA_FRAME, stamp=stamp)))

    def _run(self, fn, timeout: float = 120.0) -> tuple[bool, object]:
        """Run ``fn`` on the physics thread (directly before it starts): (True, value) or
        (False, message)."""
        if not hasattr(self, "_thread"):
            try:
                return True, fn()
            except Exception as exc:
                return False, str(exc)
        done = {"event": threading.Event()}
        self._commands.put((fn, done))
        if not done["event"].wait(timeout):
            return False, "timed out waiting for the simulation"
        if "error" in done:
            return False, str(done["error"])
        return True, done["value"]

    # -- scene ------------------------------------------------------------------------------
    def _model(self, category: str, seed: int, path: str):
        key = (category, seed, path)
        if key not in self._models:
            self._models[key] = load_object_spec(category, seed, path, self._cache / "objects")
        return self._models[key]

    def _reset(self, category: str, seed: int, path: str, pose, pose_seed: int):
        model = self._model(category, seed, path)
        T = self.cell.place_object(model, pose) if pose is not None else self.cell.reset_scene(model, pose_seed)
        self._publish_joints(seconds_to_time(self.cell.sim_time))
        self._publish_cloud()
        return model.name, T, self.cell.sim_time

    @staticmethod
    def reset_problem(req: ResetScene.Request) -> str:
        """Why a reset request is refused before anything is loaded, or ""."""
        if not req.path and not req.category:
            return "give a category (procedural object) or a path"
        if req.use_pose:
            p, q = req.pose.position, req.pose.orientation
            if why := pose_problem((p.x, p.y, p.z), (q.x, q.y, q.z, q.w)):
                return f"pose: {why}"
        return ((seed_problem("seed", req.seed) if not req.path else "")
                or (seed_problem("pose_seed", req.pose_seed) if not req.use_pose else ""))

    def _on_reset(self, req: ResetScene.Request, res: ResetScene.Response) -> ResetScene.Response:
        if why := self.reset_problem(req):   # refused: the current scene stays as it is
            res.success, res.message = False, why
            self.get_logger().warning(f"reset_scene refused: {why}")
            return res
        pose = pose_to_matrix(req.pose) if req.use_pose else None
        ok, value = self._run(lambda: self._reset(req.category, int(req.seed), req.path, pose, int(req.pose_seed)))
        res.success = ok
        if ok:
            name, T, t = value
            res.object_name, res.pose, res.stamp = name, matrix_to_pose(T), seconds_to_time(t)
            res.message = f"{name} at rest"
        else:  # the model is loaded before the scene changes: a bad file leaves the old scene
            res.message = value
            self.get_logger().warning(f"reset_scene failed: {value}")
        return res

    def _on_capture(self, _req, res: Trigger.Response) -> Trigger.Response:
        ok, value = self._run(lambda: (self._publish_cloud(), self.cell.sim_time)[1])
        res.success, res.message = ok, (f"cloud published, stamp {value:.3f} s" if ok else str(value))
        return res

    def _on_object_state(self, _req, res: GetObjectState.Response) -> GetObjectState.Response:
        def read():
            return (self.cell.world.object_name, self.cell.object_pose(), self.cell.rise_max, self.cell.holding())

        ok, value = self._run(read)
        res.valid = ok
        if ok:
            res.object_name, T, res.rise_max, res.held = value[0], value[1], float(value[2]), bool(value[3])
            res.pose = matrix_to_pose(T)
        return res

    def _on_gripper(self, req: GripperCommand.Request, res: GripperCommand.Response) -> GripperCommand.Response:
        why = gripper_command_problem(req.width, req.force, self.cell.config.gripper.max_width)
        if why:   # refused: the fingers do not move; the answer still reports their state
            self.get_logger().warning(f"gripper command refused: {why}")

        def move():
            if req.width >= 0 and not why:
                self.cell.set_gripper(float(req.width), float(req.force) if req.force > 0 else None)
            return self.cell.gripper_width(), self.cell.holding()

        ok, value = self._run(move)
        if ok:
            res.width, res.holding = float(value[0]), bool(value[1])
        else:
            res.width, res.holding = -1.0, False
        res.success, res.message = ok and not why, why or ("" if ok else str(value))
        return res

    # -- trajectories -------------------------------------------------------------------------
    def _on_goal(self, goal) -> GoalResponse:
        if self._busy.locked():
            self.get_logger().warning("follow_trajectory: busy with another trajectory; goal rejected")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _execute_trajectory(self, goal_handle):
        result = FollowTrajectory.Result()
        with self._busy:
            try:
                traj = from_joint_trajectory(goal_handle.request.trajectory, JOINT_NAMES)
            except TrajectoryFormatError as exc:
                result.message = str(exc)
                goal_handle.abort()
                return result
            ok, value = self._run(lambda: (self.cell.commanded_positions, self.cell.joint_positions()))
            if not ok:
                result.message = str(value)
                goal_handle.abort()
                return result
            q_set, q_now = value
            gap = float(min(np.abs(traj.positions[0] - q_set).max(), np.abs(traj.positions[0] - q_now).max()))
            if gap > 0.05:
                result.message = (f"trajectory starts {gap:.3f} rad away from both the current setpoint and the "
                                  "measured joints (limit 0.05)")
                goal_handle.abort()
                return result
            feedback = FollowTrajectory.Feedback()
            n = len(traj.times)

            def on_sample(k: int) -> None:
                if k % 12 == 0 or k == n - 1:
                    feedback.point_index, feedback.progress = k, (k + 1) / n
                    goal_handle.publish_feedback(feedback)

            ok, value = self._run(lambda: self.cell.follow(traj, lambda: goal_handle.is_cancel_requested, on_sample),
                                     timeout=traj.duration * 20 + 60)
            if not ok:
                result.message = value
                goal_handle.abort()
                return result
            done, err = value
            result.points_executed, result.max_tracking_error = int(done), float(err)
            if done < n:
                result.message = f"cancelled after {done} of {n} points; stopped smoothly"
                goal_handle.canceled()
            else:
                result.success, result.message = True, ""
                goal_handle.succeed()
            return result

    def destroy_node(self) -> None:
        self._running = False
        if hasattr(self, "_thread"):
            self._thread.join(5.0)
        self._action.destroy()
        self.cell.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SimRobot, args, threads=4)


if __name__ == "__main__":
    raise SystemExit(main())
