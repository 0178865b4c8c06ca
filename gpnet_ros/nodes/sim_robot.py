"""sim_robot: the PyBullet robot cell (gpnet_ros.sim.robot_world) as a ROS 2 node.

One thread owns the physics and runs it continuously, paced at ``real_time_factor`` times real
time (0 = as fast as it goes); everything else reaches it through a command queue. Publishes:
  /clock              rosgraph_msgs/Clock (sim time at clock_rate, 50 sim Hz; the other nodes may run on it)
  /joint_states       sensor_msgs/JointState (six arm joints + the two finger joints)
  /camera/points      sensor_msgs/PointCloud2 in camera_depth_optical_frame (right after a reset
                      and every camera_period s of sim time; the robot is in the picture)
  /camera/color/image_raw, /camera/color/camera_info   sensor_msgs/Image (rgb8) + CameraInfo of the
                      same camera, each time the gripper closes (grasp_images): the moment of the grasp
  /tf_static          tf2_msgs/TFMessage (latched): world -> base_link, ur_description's fixed
                      joints (base_link -> base, wrist_3_link -> flange -> tool0), tool0 -> the
                      2F-85 fingertip TCP, world -> camera_link -> camera_depth_optical_frame
  /tf                 tf2_msgs/TFMessage: the six arm joints' frames (forward kinematics of the
                      joint states, ur_description names), at tf_rate
Serves (as ur_robot_driver and a Robotiq 2F-85 driver on Jazzy do):
  /scaled_joint_trajectory_controller/follow_joint_trajectory   control_msgs/action/FollowJointTrajectory
                      (UR joint names; one goal at a time, a goal while busy is rejected; path and goal
                      tolerances and error codes as control_msgs defines them; cancel = smooth Ruckig stop)
  /robotiq_gripper_controller/gripper_cmd   control_msgs/action/GripperCommand (position = opening in m,
                      max_effort N per finger, 0 = default; result: position, effort, stalled = blocked
                      by an object, reached_goal)
  ~/reset_scene       gpnet_msgs/srv/ResetScene (procedural category + seed, or a mesh/URDF path)
  ~/object_state      gpnet_msgs/srv/GetObjectState (for judging only, never for planning)
  ~/reset_clutter     gpnet_msgs/srv/ResetClutter: a seeded pile or packed row of objects
  ~/scene_state       gpnet_msgs/srv/GetSceneState: every object's pose, on the table, held (judging)
  ~/remove_held       std_srvs/srv/Trigger: take away the held object (the clutter protocol's drop)
  ~/remove_fallen     std_srvs/srv/Trigger: settle, then take away the objects knocked off the table
  ~/capture           std_srvs/srv/Trigger: publish a camera cloud now

Bad requests are answered with success = false and the reason and change nothing (scene,
gripper): reset_scene without category or path, a missing or corrupt file, a negative seed, a
non-finite pose or a non-unit quaternion; gripper goals outside [0, the 2F-85 stroke] or with a
max_effort outside [0, 200] N; trajectories with other joints (INVALID_JOINTS), no points, NaN,
times that do not increase or a start away from the arm (INVALID_GOAL). Every parameter is read
at start-up (read-only). Trajectory checks live in gpnet_ros.trajectories.tracking, the physics
thread in gpnet_ros.sim.physics_loop.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from control_msgs.action import FollowJointTrajectory, GripperCommand
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectoryPoint

from gpnet_msgs.srv import GetObjectState, GetSceneState, ResetClutter, ResetScene
from gpnet_ros.core.request_checks import gripper_command_problem, pose_problem, seed_problem
from gpnet_ros.kinematics.ur5 import JOINT_NAMES, tcp_transform
from gpnet_ros.kinematics.ur_frames import BASE_LINK, FIXED_JOINTS, T_BASE_LINK_BASE, TOOL0, joint_transforms
from gpnet_ros.nodes.node_runner import StartupError, run_node
from gpnet_ros.objects.loaders import load_object_spec, parse_object_spec
from gpnet_ros.objects.scaling import fit_for_clutter
from gpnet_ros.ros.goal_slot import GoalSlot
from gpnet_ros.ros.names import (
    ARM_ACTION,
    CAMERA_IMAGE,
    CAMERA_INFO,
    CAMERA_POINTS,
    CLOCK,
    GRIPPER_ACTION,
    JOINT_STATES,
)
from gpnet_ros.ros.parameters import Param, declare_parameters
from gpnet_ros.ros.pointcloud2 import xyz_to_cloud
from gpnet_ros.ros.robot_messages import (
    TrajectoryFormatError,
    from_joint_trajectory,
    joint_tolerances,
    matrix_to_pose,
    pose_to_matrix,
    seconds_to_time,
)
from gpnet_ros.ros.tf_buffer import TfBroadcaster
from gpnet_ros.sim.clutter import LAYOUTS, SETTLE_STEPS, ClutterScene
from gpnet_ros.sim.physics_loop import PhysicsLoop, Stopping
from gpnet_ros.sim.robot_world import CellConfig, RobotCell
from gpnet_ros.sim.scene_camera import CameraPose
from gpnet_ros.trajectories.tracking import PathMonitor, goal_tolerance_problem, prepare_trajectory

FINGER_NAMES = ("left_finger_joint", "right_finger_joint")
CAMERA_LINK, CAMERA_FRAME = "camera_link", "camera_depth_optical_frame"
#: T_camera_link_optical (REP 103: the link x forward, z up; the optical frame z forward, x right, y down)
T_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


class _Every:
    """A sim-time rate: ``due(t)`` is true at most once per ``period`` s (the first call is)."""

    def __init__(self, period: float) -> None:
        self.period, self.last = float(period), -1e9

    def due(self, t: float) -> bool:
        if t - self.last >= self.period - 1e-9:
            self.last = t
            return True
        return False


class SimRobot(Node):
    def __init__(self) -> None:
        super().__init__("sim_robot")
        v = declare_parameters(self, [Param(*spec, read_only=True) for spec in (   # all read once at start-up
            ("real_time_factor", 10.0, "sim seconds per wall second (0 = unpaced)", (0.0, 1000.0)),
            ("idle_real_time_factor", 1.0, "the pace while no command runs (no trajectory, gripper motion or reset): "
             "the world only holds still then, and a slower pace leaves the CPU to the planner (at most "
             "real_time_factor; 0 = real_time_factor)", (0.0, 1000.0)),
            ("camera_period", 2.0, "sim seconds between camera clouds (0 = only right after a reset)", (0.0, 600.0)),
            ("depth_noise", 0.001, "std of the depth noise, m. Its generator is seeded at every reset with the "
             "reset's pose_seed (reset_clutter: its seed), so a scene's clouds repeat, and are those `gpnet "
             "protocol` / `gpnet clutter` plan on in process", (0.0, 0.05)),
            ("joint_state_rate", 50.0, "joint state rate (sim Hz)", (1.0, 500.0)),
            ("clock_rate", 50.0, "/clock rate (sim Hz; at most the 120 Hz control rate). Every message wakes "
             "every use_sim_time node: at real_time_factor 10 this is 500 messages a wall second", (1.0, 1000.0)),
            ("tf_rate", 10.0, "rate of the arm's frames on /tf (sim Hz; at most the joint state rate)", (0.5, 500.0)),
            ("camera.distance", 0.6, "camera distance", (0.1, 3.0)),
            ("camera.elevation_deg", 55.0, "camera elevation_deg", (5.0, 90.0)),
            ("camera.azimuth_deg", -90.0, "camera azimuth_deg", (-360.0, 360.0)),
            ("gui", False, "open the PyBullet window", None),
            ("object", "soda_can:0", "scene at start: 'category:seed' (procedural) or a mesh/URDF path (then: "
             "~/reset_scene)", None),
            ("cache_dir", "", "where objects and URDFs are written", None),
            ("arm_action", ARM_ACTION, "FollowJointTrajectory action (ur_robot_driver's default)", None),
            ("gripper_action", GRIPPER_ACTION, "GripperCommand action of the 2F-85", None),
            ("tcp_frame", "gripper_tcp", "frame at the 2F-85's grasp centre, child of tool0", None),
            ("goal_tolerance", 0.02, "default goal tolerance per joint, rad (a goal's JointTolerance 0 means this)",
             (0.0, 1.0)),
            ("grasp_images", True, "publish a colour image (camera/color/image_raw + camera_info) each time the "
             "gripper closes: the moment of the grasp, for pictures", None),
            ("goal_time_tolerance", 1.0, "default sim s after the trajectory's end to reach the goal tolerance",
             (0.0, 60.0)))])
        self._camera_period, self._noise = v["camera_period"], v["depth_noise"]
        self._states, self._tf_rate = _Every(1.0 / v["joint_state_rate"]), _Every(1.0 / v["tf_rate"])
        self._clock_rate, self._clouds = _Every(1.0 / v["clock_rate"]), _Every(self._camera_period)
        cam = [v[f"camera.{k}"] for k in ("distance", "elevation_deg", "azimuth_deg")]
        self._cache = Path(v["cache_dir"] or tempfile.mkdtemp(prefix="gpnet_sim_"))
        self._paces: list[tuple[float, float]] = []   # (sim s, wall s) per trajectory
        self._rng = np.random.default_rng(0)
        config = CellConfig(camera=CameraPose(distance=cam[0], elevation_deg=cam[1], azimuth_deg=cam[2]))
        try:
            self.cell = RobotCell(config, cache_dir=self._cache, gui=bool(v["gui"]))
        except Exception as exc:
            raise StartupError(f"sim_robot: could not start the simulation: {exc}") from exc
        self._pub_clock = self.create_publisher(Clock, CLOCK, 10)
        self._pub_joints = self.create_publisher(JointState, JOINT_STATES, 10)
        self._pub_cloud = self.create_publisher(PointCloud2, CAMERA_POINTS, qos_profile_sensor_data)
        self._grasp_images, self._image_due = bool(v["grasp_images"]), True
        self._pub_image = self.create_publisher(Image, CAMERA_IMAGE, 5)
        self._pub_info = self.create_publisher(CameraInfo, CAMERA_INFO, 5)
        self._goal_tolerance, self._goal_time = v["goal_tolerance"], v["goal_time_tolerance"]
        self._tf = TfBroadcaster(self)
        T_world_link = config.camera.matrix() @ np.linalg.inv(T_LINK_OPTICAL)
        self._tf.send_static([("world", BASE_LINK, config.T_world_base @ np.linalg.inv(T_BASE_LINK_BASE)),
                              *FIXED_JOINTS, (TOOL0, str(v["tcp_frame"]), tcp_transform(config.gripper.tcp_depth)),
                              ("world", CAMERA_LINK, T_world_link), (CAMERA_LINK, CAMERA_FRAME, T_LINK_OPTICAL)],
                             seconds_to_time(0.0))
        self._physics = PhysicsLoop(self.cell.step, lambda: self.cell.sim_time, v["real_time_factor"],
                                    v["idle_real_time_factor"], name="sim_robot-physics")
        self._run = self._physics.run
        self._arm_slot, self._gripper_slot = GoalSlot(), GoalSlot()   # one goal at a time on each action
        self._models: dict = {}
        self._scene = ClutterScene(self.cell)   # a cluttered table's objects (empty: the single object)
        self.cell.on_step = self._after_step
        group = ReentrantCallbackGroup()
        self._action = ActionServer(self, FollowJointTrajectory, str(v["arm_action"]), self._execute_trajectory,
                                    goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT,
                                    callback_group=group)
        self._gripper_action = ActionServer(self, GripperCommand, str(v["gripper_action"]), self._on_gripper,
                                            goal_callback=self._on_gripper_goal, callback_group=group)
        self.create_service(ResetScene, "~/reset_scene", self._on_reset, callback_group=group)
        self.create_service(GetObjectState, "~/object_state", self._on_object_state, callback_group=group)
        self.create_service(Trigger, "~/capture", self._on_capture, callback_group=group)
        self.create_service(ResetClutter, "~/reset_clutter", self._on_reset_clutter, callback_group=group)
        self.create_service(GetSceneState, "~/scene_state", self._on_scene_state, callback_group=group)
        self.create_service(Trigger, "~/remove_held", self._on_remove_held, callback_group=group)
        self.create_service(Trigger, "~/remove_fallen", self._on_remove_fallen, callback_group=group)
        start = str(v["object"])
        ok, message = self._run(lambda: self._reset(*parse_object_spec(start), None, 0))
        if not ok:
            raise StartupError(f"sim_robot: could not load the start object '{start}': {message}")
        self._physics.start()
        self.get_logger().info(f"sim_robot up: real_time_factor {self._physics.real_time_factor:g}, camera every "
                               f"{self._camera_period:g} s, object {self.cell.world.object_name}")

    # -- physics thread --------------------------------------------------------------------
    def _after_step(self) -> None:
        if not self._physics.running or not self.context.ok():  # shutting down: nothing may be published any
            self._physics.stop(timeout=0.0)                      # more, and a running command ends now
            raise Stopping("sim_robot is shutting down")
        t = self.cell.sim_time
        stamp = seconds_to_time(t)
        if self._clock_rate.due(t):
            self._pub_clock.publish(Clock(clock=stamp))
        if self._states.due(t):
            self._publish_joints(stamp)
        if self._camera_period > 0 and self._clouds.due(t):
            self._publish_cloud()
        self._physics.pace()

    def _publish_joints(self, stamp) -> None:
        q, qd = self.cell.joint_states()
        self._pub_joints.publish(JointState(header=Header(stamp=stamp), name=list(JOINT_NAMES) + list(FINGER_NAMES),
                                            position=q.tolist(), velocity=qd.tolist()))
        if self._tf_rate.due(self.cell.sim_time):   # /tf costs every subscriber: at tf_rate only
            self._tf.send(joint_transforms(q[:len(JOINT_NAMES)].tolist()), stamp)

    def _publish_cloud(self) -> None:
        self._clouds.last = self.cell.sim_time   # the next periodic cloud a period after this one
        pts = self.cell.render_cloud(self._noise, self._rng)
        stamp = seconds_to_time(self.cell.sim_time)
        self._pub_cloud.publish(xyz_to_cloud(pts, Header(frame_id=CAMERA_FRAME, stamp=stamp)))

    def _note_pace(self, sim_s: float, wall_s: float, every: int = 20) -> None:
        """Log the pace of the trajectories (sim s per wall s) every ``every`` of them: the median
        and the whole-motion ratio, against real_time_factor (the physics may not keep up)."""
        self._paces.append((sim_s, wall_s))
        if len(self._paces) % every == 0:
            ratios = sorted(s / max(w, 1e-9) for s, w in self._paces[-every:])
            total = sum(s for s, _ in self._paces) / max(sum(w for _, w in self._paces), 1e-9)
            self.get_logger().info(f"motion pace: {ratios[len(ratios) // 2]:.1f}x real time (median of the last "
                                   f"{every} trajectories), {total:.1f}x over all {len(self._paces)}; "
                                   f"real_time_factor {self._physics.real_time_factor:g}")

    def _publish_colour(self) -> None:
        """The colour view now (camera/color/image_raw, rgb8) and its intrinsics (camera_info),
        in the depth camera's optical frame (one simulated camera renders both)."""
        rgb = self.cell.render_colour()
        header = Header(frame_id=CAMERA_FRAME, stamp=seconds_to_time(self.cell.sim_time))
        h, w = rgb.shape[:2]
        self._pub_image.publish(Image(header=header, height=h, width=w, encoding="rgb8", is_bigendian=0,
                                      step=3 * w, data=rgb.tobytes()))
        c = self.cell.config.intrinsics
        self._pub_info.publish(CameraInfo(header=header, height=h, width=w, distortion_model="plumb_bob",
                                          d=[0.0] * 5, k=[c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
                                          r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                                          p=[c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0]))

    # -- scene ------------------------------------------------------------------------------
    def _model(self, category: str, seed: int, path: str):
        key = (category, seed, path)
        if key not in self._models:
            self._models[key] = load_object_spec(category, seed, path, self._cache / "objects")
        return self._models[key]

    def _reset(self, category: str, seed: int, path: str, pose, pose_seed: int):
        model = self._model(category, seed, path)
        self._image_due = True   # a new scene: its first grasp gets an image
        self._scene.clear()
        T = self.cell.place_object(model, pose) if pose is not None else self.cell.reset_scene(model, pose_seed)
        self._rng = np.random.default_rng(pose_seed)   # the scene's clouds repeat (depth_noise)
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

    def _on_reset_clutter(self, req: ResetClutter.Request, res: ResetClutter.Response) -> ResetClutter.Response:
        why = clutter_problem(req)
        if not why:
            try:   # every model loads before the scene changes: a bad file leaves the old scene
                models = [self._model(c, int(k), "") for c, k in zip(req.categories, req.seeds, strict=True)]
                models += [self._model("", 0, path) for path in req.paths]
                if req.fit_gripper:
                    models = [fit_for_clutter(m, self._cache / "objects") for m in models]
            except Exception as exc:
                why = f"could not load the objects: {exc}"
        if why:
            res.success, res.message = False, why
            self.get_logger().warning(f"reset_clutter refused: {why}")
            return res

        def build():
            self._image_due = True
            placed = self._scene.build(req.layout, models, int(req.seed))
            self._rng = np.random.default_rng(int(req.seed))   # the scene's clouds repeat (depth_noise)
            self._publish_joints(seconds_to_time(self.cell.sim_time))
            self._publish_cloud()
            return [(o.name, self._scene.pose(o)) for o in placed], self.cell.sim_time

        ok, value = self._run(build)
        res.success = ok
        if ok:
            placed, t = value
            res.object_names = [n for n, _ in placed]
            res.poses = [matrix_to_pose(T) for _, T in placed]
            res.stamp = seconds_to_time(t)
            res.message = f"{len(placed)} of {len(models)} objects on the table ({req.layout})"
        else:
            res.message = value
            self.get_logger().warning(f"reset_clutter failed: {value}")
        return res

    def _on_scene_state(self, _req, res: GetSceneState.Response) -> GetSceneState.Response:
        def read():
            if self._scene.objects:
                on_table, held = self._scene.on_table(), self._scene.held()
                return [(o.name, self._scene.pose(o), o in on_table, held is not None and o.body == held.body)
                        for o in self._scene.objects], self.cell.sim_time
            if self.cell.world.object_name is None:
                return [], self.cell.sim_time
            T = self.cell.object_pose()
            return [(self.cell.world.object_name, T, self._scene.within_table(T[:3, 3]), self._holding())], \
                self.cell.sim_time

        ok, value = self._run(read)
        res.valid = ok
        if ok:
            value, t = value
            res.stamp = seconds_to_time(t)
            res.object_names = [v[0] for v in value]
            res.poses = [matrix_to_pose(v[1]) for v in value]
            res.on_table = [bool(v[2]) for v in value]
            res.held = [bool(v[3]) for v in value]
        return res

    def _holding(self) -> bool:
        """Both fingers touch an object (of the cluttered scene, or the single object)."""
        if self._scene.objects:
            return self._scene.held() is not None
        return self.cell.world.object_name is not None and self.cell.holding()

    def _on_remove_held(self, _req, res: Trigger.Response) -> Trigger.Response:
        def remove():
            held = self._scene.held()
            if held is not None:
                self._scene.remove(held)
                self._scene.settle(SETTLE_STEPS)     # what leaned on it comes to rest
                return held.name
            if self._holding():
                name = self.cell.world.object_name
                self.cell.clear_object()
                return name
            return ""

        ok, value = self._run(remove)
        res.success = bool(ok and value)
        res.message = (f"removed {value}" if value else "no object is held") if ok else str(value)
        return res

    def _on_remove_fallen(self, _req, res: Trigger.Response) -> Trigger.Response:
        def remove():
            if not self._scene.objects:
                return []
            self._scene.settle(SETTLE_STEPS)         # what the attempt pushed comes to rest first
            return [o.name for o in self._scene.remove_fallen(keep=self._scene.held())]

        ok, value = self._run(remove)
        res.success = ok
        res.message = (("took away " + ", ".join(value)) if value else "none had left the table") if ok else str(value)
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

    def _on_gripper_goal(self, _goal) -> GoalResponse:
        return self._gripper_slot.accept(self.get_logger(), "gripper_cmd")

    def _on_gripper(self, goal_handle) -> GripperCommand.Result:
        try:
            return self._gripper_goal(goal_handle)
        finally:
            self._gripper_slot.release()

    def _gripper_goal(self, goal_handle) -> GripperCommand.Result:
        """Move the fingers to ``command.position`` (opening, m) with ``max_effort`` (N per
        finger, 0 = default); the result reports where they stopped. Refused goals abort and the
        fingers do not move."""
        cmd = goal_handle.request.command
        width, force = float(cmd.position), float(cmd.max_effort)
        why = ("" if not width < 0 else f"position {width:g} m is below 0 (closed)") or \
            gripper_command_problem(width, force, self.cell.config.gripper.max_width)
        default_force = self.cell.config.gripper.finger_force

        def move():
            if not why:
                now = self.cell.gripper_width()
                closing, opening = width < now - 1e-3, width > now + 1e-3
                self.cell.set_gripper(width, force if force > 0 else None)
                # one image per grasp: at the first close after an opening (a closed gripper asked
                # again, as the executor's "still holding?" does, makes none)
                if closing and self._image_due and self._grasp_images:
                    self._publish_colour()
                    self._image_due = False
                elif opening:
                    self._image_due = True
            return self.cell.gripper_width(), self._holding()

        ok, value = self._run(move)
        result = GripperCommand.Result()
        if ok:
            result.position, held = float(value[0]), bool(value[1])
            result.reached_goal, result.stalled = gripper_outcome(width, result.position, held)
            result.reached_goal = result.reached_goal and not why
            result.effort = (force if force > 0 else default_force) if result.stalled else 0.0
        if why or not ok:
            self.get_logger().warning(f"gripper goal refused: {why or value}")
            goal_handle.abort()
        else:
            goal_handle.succeed()
        return result

    # -- trajectories -------------------------------------------------------------------------
    def _on_goal(self, _goal) -> GoalResponse:
        return self._arm_slot.accept(self.get_logger(), "follow_joint_trajectory")

    def _execute_trajectory(self, goal_handle):
        try:
            return self._trajectory_goal(goal_handle)
        finally:
            self._arm_slot.release()

    def _trajectory_goal(self, goal_handle):
        goal = goal_handle.request
        R = FollowJointTrajectory.Result
        result = R(error_code=R.SUCCESSFUL)

        def fail(code: int, message: str):
            result.error_code, result.error_string = code, message
            self.get_logger().warning(f"follow_joint_trajectory: {message}")
            goal_handle.abort()
            return result

        try:
            traj = from_joint_trajectory(goal.trajectory, JOINT_NAMES)
            path_tol = joint_tolerances(goal.path_tolerance, JOINT_NAMES, np.inf)
            goal_tol = joint_tolerances(goal.goal_tolerance, JOINT_NAMES, self._goal_tolerance)
        except TrajectoryFormatError as exc:
            return fail(R.INVALID_JOINTS if exc.wrong_joints else R.INVALID_GOAL, str(exc))
        if goal.multi_dof_trajectory.points:
            return fail(R.INVALID_JOINTS, "this arm has no multi-DOF joints (multi_dof_trajectory must be empty)")
        ok, value = self._run(lambda: (self.cell.commanded_positions, self.cell.joint_positions()))
        if not ok:
            return fail(R.INVALID_GOAL, str(value))
        # waypoints at any times (a MoveIt plan) become control-period samples, as a joint
        # trajectory controller interpolates them
        has_velocities = all(len(p.velocities) == len(JOINT_NAMES) for p in goal.trajectory.points)
        traj, why = prepare_trajectory(traj.times, traj.positions, traj.velocities if has_velocities else None,
                                       self.cell.config.control_period, *value)
        if traj is None:
            return fail(R.INVALID_GOAL, why)
        t_goal = goal.goal_time_tolerance.sec + goal.goal_time_tolerance.nanosec * 1e-9
        t_goal = t_goal if t_goal > 0 else self._goal_time
        n = len(traj.times)
        feedback = FollowJointTrajectory.Feedback(joint_names=list(JOINT_NAMES))
        monitor = PathMonitor(traj.positions, path_tol, JOINT_NAMES)

        def on_sample(k: int) -> None:   # physics thread, after the step of sample k
            q = self.cell.joint_positions()
            err = monitor.error(k, q)
            if k % 12 == 0 or k >= n - 1:
                feedback.header.stamp = seconds_to_time(self.cell.sim_time)
                feedback.desired = JointTrajectoryPoint(positions=[float(x) for x in traj.positions[min(k, n - 1)]])
                feedback.actual = JointTrajectoryPoint(positions=[float(x) for x in q])
                feedback.error = JointTrajectoryPoint(positions=[float(x) for x in -err])
                goal_handle.publish_feedback(feedback)

        def run():
            wall0, sim0 = time.monotonic(), self.cell.sim_time
            done, _ = self.cell.follow(traj, lambda: goal_handle.is_cancel_requested or bool(monitor.violation),
                                       on_sample)
            settle = 0   # within goal_time_tolerance of the end the joints must reach the goal
            periods = int(t_goal / self.cell.config.control_period)
            while done == n and settle < periods and np.any(
                    np.abs(self.cell.joint_positions() - traj.positions[-1]) > goal_tol):
                self.cell.step()
                settle += 1
            self._note_pace(self.cell.sim_time - sim0, time.monotonic() - wall0)
            return done, self.cell.joint_positions() - traj.positions[-1]

        ok, value = self._run(run, timeout=traj.duration * 20 + t_goal * 20 + 60)
        if not ok:
            return fail(R.INVALID_GOAL, str(value))
        done, final_err = value
        if monitor.violation:
            return fail(R.PATH_TOLERANCE_VIOLATED, f"{monitor.violation}; stopped smoothly")
        if done < n:
            result.error_string = f"cancelled after {done} of {n} points; stopped smoothly"
            goal_handle.canceled()
            return result
        if why := goal_tolerance_problem(final_err, goal_tol, JOINT_NAMES, t_goal):
            return fail(R.GOAL_TOLERANCE_VIOLATED, why)
        goal_handle.succeed()
        return result

    def destroy_node(self) -> None:
        self._physics.stop(timeout=5.0)
        self._action.destroy()
        self._gripper_action.destroy()
        self.cell.close()
        super().destroy_node()


def gripper_outcome(commanded: float, position: float, held: bool, tolerance: float = 0.002) -> tuple[bool, bool]:
    """(reached_goal, stalled) of a GripperCommand that asked for opening ``commanded`` (m) and
    stopped at ``position`` (m), ``held`` when both fingers touch an object. An object between
    the fingers stalls them wherever they stopped, as a 2F-85's object detection reports: a
    thin wall (a small bowl's rim, 1-2 mm) blocks them within ``tolerance`` of closed, and is
    still held, not "reached closed on nothing"."""
    if held:
        return False, True
    return abs(position - commanded) < tolerance, False


def clutter_problem(req: ResetClutter.Request) -> str:
    """Why a reset_clutter request is refused before anything is loaded, or ""."""
    if req.layout not in LAYOUTS:
        return f"layout must be one of {LAYOUTS}, got '{req.layout}'"
    if len(req.categories) != len(req.seeds):
        return f"give one seed per category ({len(req.categories)} categories, {len(req.seeds)} seeds)"
    if not req.categories and not req.paths:
        return "give at least one object (categories + seeds, or paths)"
    return next((why for k in req.seeds if (why := seed_problem("seed", int(k)))), "") or \
        seed_problem("layout seed", int(req.seed))


def main(args: list[str] | None = None) -> int:
    return run_node(SimRobot, args, threads=4)


if __name__ == "__main__":
    raise SystemExit(main())
