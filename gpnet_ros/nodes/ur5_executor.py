"""ur5_executor: the ``execute_grasp`` action (gpnet_msgs/action/ExecuteGrasp) over the ROS-free
grasp executor (gpnet_ros.trajectories.grasp_execution).

For each candidate in order: analytic IK (all branches and windings), the collision-free,
within-limits branch nearest the current joints for the pre-grasp, grasp and lift poses, a
straight approach; the first candidate with a plan is executed with Ruckig motions
(time-optimal, jerk-limited, within the joint limits), streamed to the robot's
FollowJointTrajectory action (ur_robot_driver's, or sim_robot's); feedback by phase; cancel at any
point stops the arm smoothly.
A goal that arrives while another runs is REJECTED (the caller retries or waits). A robot
process that dies mid-trajectory aborts the goal with "robot error: ..." (its feedback stops for
``robot_timeout`` s, or a new process takes its name); the next goal drives the new process.
Parameters are read once at start (read-only).

Bad goals get a result with a reason and the node keeps serving (gpnet_ros.core.request_checks):
no candidates, a non-finite or negative lift_height / pre_grasp_distance, or an unknown frame
abort the goal; a bad candidate (non-finite position, a zero or non-finite quaternion, one whose
norm is more than 0.01 away from 1, a width outside the 2F-85 stroke) is skipped
with its reason in skipped_indices / skipped_reasons, like an IK failure, and the others are
still tried. Quaternions within 0.01 of unit norm are normalised (the same rotation).

Robot side, standard ROS 2 interfaces only (the same for sim_robot and a real UR5 + 2F-85):
  /joint_states            sensor_msgs/JointState (``joint_names``: UR names by default)
  ``arm_action``           control_msgs/action/FollowJointTrajectory
                           (/scaled_joint_trajectory_controller/follow_joint_trajectory)
  ``gripper_action``       control_msgs/action/GripperCommand (/robotiq_gripper_controller/gripper_cmd);
                           an opening w maps to position gripper.position_closed + w / stroke *
                           (gripper.position_open - gripper.position_closed): metres by default, a
                           Robotiq driver's knuckle angle when those two are set to its values
  /tf, /tf_static          tf2_msgs/TFMessage: grasps are transformed into ``base_frame`` (``base``,
                           the arm's DH base frame as ur_description names it)
  ~/calibrate              std_srvs/Trigger: the markerless hand-eye calibration of the camera
                           (gpnet_ros.nodes.camera_calibration: /camera/points, the camera mount on
                           /tf_static, ``calibration.*`` parameters)
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory, GripperCommand
from control_msgs.msg import JointTolerance
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gpnet_msgs.action import ExecuteGrasp
from gpnet_ros.core.cell_defaults import PRE_GRASP_DISTANCE
from gpnet_ros.core.request_checks import execute_goal_problem, grasp_candidate_problem
from gpnet_ros.gripper.spec import STROKE
from gpnet_ros.kinematics.ur5 import JOINT_NAMES, JointLimits
from gpnet_ros.kinematics.ur_frames import BASE
from gpnet_ros.nodes.camera_calibration import CameraCalibration, calibration_parameters
from gpnet_ros.nodes.node_runner import StartupError, run_node
from gpnet_ros.ros.action_client import ThreadSafeActionClient
from gpnet_ros.ros.endpoint_watch import EndpointWatch
from gpnet_ros.ros.futures import send_goal, wait_future
from gpnet_ros.ros.goal_slot import GoalSlot
from gpnet_ros.ros.names import ARM_ACTION, EXECUTE_GRASP, GRIPPER_ACTION, JOINT_STATES
from gpnet_ros.ros.parameters import Param, declare_parameters
from gpnet_ros.ros.robot_messages import pose_to_matrix, to_joint_trajectory
from gpnet_ros.ros.tf_buffer import TfBuffer, TransformLookupError
from gpnet_ros.trajectories.grasp_execution import ExecutionConfig, GraspExecutor, Phase


class RosRobot:
    """The executor's Robot interface over the robot's FollowJointTrajectory and GripperCommand
    actions and its joint states."""

    def __init__(self, node: "UR5Executor") -> None:
        self.node = node
        self.poll = lambda: None   # set per goal: checks the goal's cancel request
        self._last_gripper: tuple[float, float | None] | None = None
        # the robot process this goal began with (one per goal): a respawned robot mid-goal has
        # lost the arm's and the object's state, so the goal fails instead of going on with it
        self.process = EndpointWatch(node, f"{node.arm_action}/_action/status")

    def _same_process(self) -> None:
        if lost := self.process.lost(fresh=True):
            raise RuntimeError(f"{lost.lstrip('/')} during the goal")

    def joint_positions(self) -> np.ndarray:
        q = self.node.latest_joints()
        if q is None:
            raise RuntimeError("no /joint_states received from the robot")
        return q

    def follow(self, trajectory, should_stop=None) -> tuple[int, float]:
        node = self.node
        goal = FollowJointTrajectory.Goal(trajectory=to_joint_trajectory(trajectory, node.joint_names, Header()))
        # the executor judges tracking itself (max_tracking_error); the robot checks the end point
        goal.goal_tolerance = [JointTolerance(name=n, position=node.max_tracking_error) for n in node.joint_names]
        if not node.follow_client.wait_for_server(timeout_sec=10.0):
            raise RuntimeError(f"the robot's {node.arm_action} action is not available")
        self._same_process()
        heard = [time.monotonic()]     # the robot's last feedback: it sends some every few samples
        worst = [0.0]                  # largest |desired - actual| the feedback reported, rad

        def on_feedback(msg) -> None:
            heard[0] = time.monotonic()
            if msg.feedback.error.positions:
                worst[0] = max(worst[0], float(np.max(np.abs(msg.feedback.error.positions))))

        handle = send_goal(node.follow_client, goal, 10.0, feedback_callback=on_feedback)
        if handle is None:
            raise RuntimeError("the robot rejected the trajectory (busy?)")
        result = handle.get_result_async()
        cancelled = False
        heard[0] = time.monotonic()
        while not result.done():
            self.poll()
            if not cancelled and should_stop is not None and should_stop():
                handle.cancel_goal_async()   # the robot brakes smoothly (Ruckig) and reports
                cancelled = True
            if wait_future(result, 0.02):
                break
            # a killed robot never answers: its endpoints leave the graph (or a new process takes
            # its name), and its feedback stops
            if lost := self.process.lost():
                raise RuntimeError(f"{lost.lstrip('/')} during a trajectory")
            if time.monotonic() - heard[0] > node.robot_timeout:
                raise RuntimeError(f"no feedback from the robot for {node.robot_timeout:g} s during a trajectory")
        response = result.result()
        res, R = response.result, FollowJointTrajectory.Result
        n = len(trajectory.times)
        if response.status == GoalStatus.STATUS_SUCCEEDED:
            return n, worst[0]
        if response.status == GoalStatus.STATUS_CANCELED:
            return 0, worst[0]        # fewer than all samples: the executor reports "cancelled"
        if res.error_code == R.GOAL_TOLERANCE_VIOLATED:   # e.g. the fingers pushed by contact
            return n, max(worst[0], node.max_tracking_error * 1.001)
        raise RuntimeError(f"the robot refused the trajectory (error code {res.error_code}): {res.error_string}")

    def _gripper(self, width: float, force: float | None) -> tuple[float, bool]:
        """Send a GripperCommand goal for opening ``width`` (m); (width reached, stalled)."""
        node = self.node
        goal = GripperCommand.Goal()
        goal.command.position, goal.command.max_effort = node.gripper_position(width), float(force or 0.0)
        if not node.gripper_client.wait_for_server(timeout_sec=10.0):
            raise RuntimeError("the robot's gripper action is not available")
        handle = send_goal(node.gripper_client, goal, 10.0)
        if handle is None:
            raise RuntimeError("the robot's gripper rejected the command")
        result = handle.get_result_async()
        if not wait_future(result, 30.0):
            raise RuntimeError("gripper command timed out")
        self._same_process()  # the answer may have come from a new robot process
        response = result.result()
        if response.status != GoalStatus.STATUS_SUCCEEDED:
            raise RuntimeError(f"the gripper refused the command (position {goal.command.position:g})")
        self._last_gripper = (width, force)
        return node.gripper_width(response.result.position), bool(response.result.stalled)

    def set_gripper(self, width: float, force: float | None = None) -> float:
        return self._gripper(width, force)[0]

    def holding(self) -> bool:
        """The fingers stall on something: the last command sent again (it returns at once),
        as GripperCommand has no query; an open gripper holds nothing."""
        if self._last_gripper is None:
            return False
        return self._gripper(*self._last_gripper)[1]


class UR5Executor(Node):
    def __init__(self) -> None:
        super().__init__("ur5_executor")
        # all read once at start-up
        v = declare_parameters(self, [Param(*spec, read_only=True) for spec in (
            ("arm_action", ARM_ACTION,
             "the arm's control_msgs/FollowJointTrajectory action"),
            ("gripper_action", GRIPPER_ACTION, "the gripper's control_msgs/GripperCommand "
             "action"),
            ("joint_names", list(JOINT_NAMES), "the arm's joint names, shoulder_pan ... wrist_3 (in /joint_states and "
             "the trajectories)"),
            ("base_frame", BASE, "frame of the arm's kinematics (ur_description's 'base': the DH base)"),
            ("gripper.position_open", STROKE, "GripperCommand position of the fully open 2F-85", (-10.0, 10.0)),
            ("gripper.position_closed", 0.0, "GripperCommand position of the closed 2F-85", (-10.0, 10.0)),
            ("transform_timeout", 5.0, "wall s a goal waits for its frame in tf", (0.0, 60.0)),
            ("robot_timeout", 10.0, "wall s without feedback from the robot before a trajectory fails", (0.5, 600.0)),
            ("velocity_scale", 1.0, "fraction of the UR5 joint velocity limit (180 deg/s)", (0.01, 1.0)),
            ("max_acceleration", 3.0, "joint acceleration limit, rad/s^2", (0.1, 40.0)),
            ("max_jerk", 15.0, "joint jerk limit, rad/s^3", (0.5, 1000.0)),
            ("pre_grasp_distance", PRE_GRASP_DISTANCE, "default back-off along -approach, m", (0.0, 0.5)),
            ("approach_speed", 0.25, "speed fraction for the final approach", (0.01, 1.0)),
            ("lift_speed", 0.5, "speed fraction for the lift", (0.01, 1.0)),
            ("table_z", 0.0, "table height in base_link, m", (-2.0, 2.0)),
            ("table_clearance", 0.0, "how far the arm links and the open gripper's bounding points stay above the "
             "table, m", (0.0, 0.2)),
            ("max_tracking_error", 0.15, "rad of tracking error before a motion fails", (0.001, 1.0)),
            ("grasp_force", 40.0, "finger force, N", (1.0, 200.0)),
            ("open_to_width", False, "open the gripper only to the grasp's width plus open_margin before the approach "
             "(else to the full stroke): in clutter the fingers then touch fewer neighbours", None),
            ("open_margin", 0.02, "with open_to_width: opening beyond the grasp's width, m", (0.0, STROKE)),
            ("straight_lines", True, "approach and lift along straight TCP lines (IK every cm; else joint-space "
             "moves, whose lift swings the TCP up to 3 cm sideways)", None))] + calibration_parameters())
        self.transform_timeout, self.robot_timeout = v["transform_timeout"], v["robot_timeout"]
        self.joint_names = [str(n) for n in v["joint_names"]]
        if len(self.joint_names) != len(JOINT_NAMES) or len(set(self.joint_names)) != len(JOINT_NAMES):
            raise StartupError(f"ur5_executor: joint_names must be 6 different names, got {self.joint_names}")
        self.arm_action, self.base_frame = str(v["arm_action"]), str(v["base_frame"])
        self.max_tracking_error = float(v["max_tracking_error"])
        self._grip_open, self._grip_closed = float(v["gripper.position_open"]), float(v["gripper.position_closed"])
        if self._grip_open == self._grip_closed:
            raise StartupError("ur5_executor: gripper.position_open and gripper.position_closed must differ")
        base = JointLimits()
        limits = JointLimits(base.lower, base.upper, tuple(x * v["velocity_scale"] for x in base.velocity),
                             (v["max_acceleration"],) * 6, (v["max_jerk"],) * 6)
        self._config = ExecutionConfig(limits=limits, **{k: v[k] for k in (
            "pre_grasp_distance", "approach_speed", "lift_speed", "table_z", "table_clearance", "max_tracking_error",
            "grasp_force", "straight_lines")}, open_margin=float(v["open_margin"]) if v["open_to_width"] else None)
        self._joints: np.ndarray | None = None
        self._joints_seq = 0
        self.slot = GoalSlot()    # one goal (or calibration) at a time, taken when a goal is accepted
        group = ReentrantCallbackGroup()
        self.follow_client = ThreadSafeActionClient(self, FollowJointTrajectory, self.arm_action, callback_group=group)
        self.gripper_client = ThreadSafeActionClient(self, GripperCommand, str(v["gripper_action"]),
                                                     callback_group=group)
        self.create_subscription(JointState, JOINT_STATES, self._on_joints, 10, callback_group=group)
        self._tf = TfBuffer(self, callback_group=group)
        self._server = ActionServer(self, ExecuteGrasp, EXECUTE_GRASP, self._execute, goal_callback=self._on_goal,
                                    cancel_callback=lambda _g: CancelResponse.ACCEPT, callback_group=group)
        self.calibration = CameraCalibration(self, v, group, RosRobot)   # ~/calibrate
        self.get_logger().info(f"ur5_executor up: arm {self.arm_action}, gripper {v['gripper_action']}; execute_grasp "
                               "ready (goals while busy are rejected)")

    @property
    def limits(self) -> JointLimits:
        return self._config.limits

    @property
    def gripper_spec(self):
        return self._config.gripper

    @property
    def max_width(self) -> float:
        return self._config.gripper.max_width

    @property
    def tcp_depth(self) -> float:
        return self._config.gripper.tcp_depth

    def lookup_or_raise(self, target: str, source: str) -> np.ndarray:
        """T_target_source from tf (waiting up to ``transform_timeout``); TransformLookupError."""
        return self._tf.lookup(target, source, self.transform_timeout)

    def gripper_position(self, width: float) -> float:
        """GripperCommand position for an opening of ``width`` m (linear between closed and open)."""
        return self._grip_closed + float(width) / self._config.gripper.max_width * (self._grip_open - self._grip_closed)

    def gripper_width(self, position: float) -> float:
        return (float(position) - self._grip_closed) / (self._grip_open - self._grip_closed) * \
            self._config.gripper.max_width

    def _on_joints(self, msg: JointState) -> None:
        try:
            self._joints = np.array([msg.position[list(msg.name).index(n)] for n in self.joint_names])
            self._joints_seq += 1
        except (ValueError, IndexError):
            pass

    def wait_fresh_joints(self, timeout: float = 5.0) -> bool:
        """Wait for a /joint_states message received after this call (the robot may have
        restarted since the last one)."""
        seq = self._joints_seq
        end = time.monotonic() + timeout
        while self._joints_seq == seq and time.monotonic() < end:
            time.sleep(0.005)
        return self._joints_seq != seq

    def _lookup(self, target: str, source: str) -> tuple[np.ndarray | None, str]:
        """(T_target_source from tf, waiting up to ``transform_timeout`` s for it (a goal may
        arrive before the robot's frames), "") or (None, why)."""
        try:
            return self._tf.lookup(target, source, self.transform_timeout), ""
        except TransformLookupError as exc:
            return None, str(exc)

    def latest_joints(self) -> np.ndarray | None:
        return None if self._joints is None else self._joints.copy()

    def _on_goal(self, _goal) -> GoalResponse:
        return self.slot.accept(self.get_logger(), "execute_grasp")

    def _execute(self, goal_handle):
        try:
            return self._run_goal(goal_handle)
        finally:
            self.slot.release()

    def _run_goal(self, goal_handle):
        goal = goal_handle.request
        result = ExecuteGrasp.Result(grasp_index=-1)
        if why := execute_goal_problem(len(goal.grasps.grasps), goal.lift_height, goal.pre_grasp_distance):
            self.get_logger().warning(f"execute_grasp: goal refused: {why}")
            result.reason = why
            goal_handle.abort()
            return result
        frame = goal.grasps.header.frame_id or "world"
        T_base_frame, why = self._lookup(self.base_frame, frame)
        if T_base_frame is None:
            result.reason = f"unknown frame '{frame}': {why} (from /tf and /tf_static)"
            goal_handle.abort()
            return result
        refused, cands = {}, []
        for i, g in enumerate(goal.grasps.grasps):   # bad candidates are skipped, the rest still tried
            p, q = g.pose.position, g.pose.orientation
            if why := grasp_candidate_problem((p.x, p.y, p.z), (q.x, q.y, q.z, q.w), g.width,
                                              self._config.gripper.max_width):
                refused[i] = f"invalid candidate: {why}"
                cands.append((np.eye(4), float(g.width)))   # placeholder, never read
            else:
                cands.append((T_base_frame @ pose_to_matrix(g.pose), float(g.width)))
        cfg = replace(self._config, lift_height=goal.lift_height or self._config.lift_height,
                      pre_grasp_distance=goal.pre_grasp_distance or self._config.pre_grasp_distance,
                      return_to_start=bool(goal.return_to_start))
        feedback = ExecuteGrasp.Feedback()

        def on_feedback(phase: Phase, index: int, progress: float) -> None:
            feedback.phase, feedback.phase_name, feedback.grasp_index, feedback.progress = \
                int(phase), phase.name.lower(), int(index), float(progress)
            goal_handle.publish_feedback(feedback)

        if not self.wait_fresh_joints():
            result.reason = "no fresh /joint_states from the robot"
            goal_handle.abort()
            return result
        robot = RosRobot(self)  # after fresh joint states: the robot process that sent them is in the graph
        executor = GraspExecutor(robot, cfg, on_feedback)
        robot.poll = lambda: executor.cancel() if goal_handle.is_cancel_requested else None
        t0 = time.perf_counter()
        try:
            res = executor.execute(cands, refused=refused)
        except Exception as exc:  # robot gone, trajectory refused: a result with the reason, node lives
            self.get_logger().error(f"execute_grasp failed: {exc}")
            result.reason = f"robot error: {exc}"
            goal_handle.abort()
            return result
        result.success, result.grasp_index, result.reason = res.success, res.grasp_index, res.reason
        result.lift_height_reached, result.object_held = float(res.lift_height_reached), bool(res.object_held)
        result.skipped_indices = [int(i) for i, _ in res.skipped]
        result.skipped_reasons = [str(r) for _, r in res.skipped]
        self.get_logger().info(f"execute_grasp: {'success' if res.success else 'failed'} with grasp "
                               f"{res.grasp_index} in {time.perf_counter() - t0:.1f} s {res.reason}")
        if res.cancelled:
            goal_handle.canceled()
        elif res.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def destroy_node(self) -> None:
        self._server.destroy()
        self.follow_client.destroy()
        self.gripper_client.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(UR5Executor, args, threads=6)


if __name__ == "__main__":
    raise SystemExit(main())
