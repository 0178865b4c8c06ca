"""Each single-goal action server (ur5_executor's execute_grasp, sim_robot's arm trajectory and
gripper) takes its slot when it accepts a goal: of two goals sent at the same moment, one is
accepted and the other REJECTED, never both accepted and run one after the other."""
from __future__ import annotations

import pytest
from builtin_interfaces.msg import Duration
from conftest import spin_until
from control_msgs.action import FollowJointTrajectory, GripperCommand
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from gpnet_msgs.action import ExecuteGrasp
from gpnet_msgs.msg import Grasp, GraspArray
from gpnet_ros.gripper.spec import STROKE
from gpnet_ros.kinematics.ur5 import JOINT_NAMES
from gpnet_ros.launch.processes import NodeProcess, ros_environment
from gpnet_ros.ros.names import ARM_ACTION, EXECUTE_GRASP, GRIPPER_ACTION

pytestmark = pytest.mark.ros


def _two_at_once(node, client, goal) -> list[bool]:
    """Send ``goal`` twice back to back; [accepted?, accepted?], after both goals have ended."""
    assert client.wait_for_server(timeout_sec=60.0)
    sends = [client.send_goal_async(goal), client.send_goal_async(goal)]
    assert spin_until(node, lambda: all(s.done() for s in sends), 30.0)
    handles = [s.result() for s in sends]
    results = [h.get_result_async() for h in handles if h.accepted]
    assert spin_until(node, lambda: all(r.done() for r in results), 60.0), "an accepted goal never ended"
    return [h.accepted for h in handles]


def test_execute_grasp_rejects_a_second_goal_sent_with_the_first(ros_node, ros_domain, tmp_path):
    # no robot: a goal in a frame nobody publishes waits transform_timeout s for it, then aborts
    ex = NodeProcess("ur5_executor", ["-p", "transform_timeout:=3.0"], env=ros_environment(ros_domain),
                     log_path=tmp_path / "ur5_executor.log").start()
    try:
        grasp = Grasp(width=0.05, score=1.0)
        grasp.pose.orientation.w = 1.0
        goal = ExecuteGrasp.Goal(grasps=GraspArray(header=Header(frame_id="nowhere"), grasps=[grasp]),
                                 lift_height=0.1)
        accepted = _two_at_once(ros_node, ActionClient(ros_node, ExecuteGrasp, EXECUTE_GRASP), goal)
        assert sorted(accepted) == [False, True], accepted
    finally:
        ex.stop()


def test_sim_robot_rejects_a_second_trajectory_and_gripper_goal(ros_node, ros_domain, tmp_path):
    sim = NodeProcess("sim_robot", ["-p", "camera_period:=0.0", "-p", "real_time_factor:=1.0",
                                    "-p", "object:=soda_can:1001"], env=ros_environment(ros_domain),
                      log_path=tmp_path / "sim_robot.log").start()
    try:
        joints: list[JointState] = []
        ros_node.create_subscription(JointState, "/joint_states", joints.append, 10)
        assert spin_until(ros_node, lambda: bool(joints), 60.0)
        q = [joints[-1].position[list(joints[-1].name).index(n)] for n in JOINT_NAMES]
        hold = FollowJointTrajectory.Goal(trajectory=JointTrajectory(joint_names=list(JOINT_NAMES), points=[
            JointTrajectoryPoint(positions=q, time_from_start=Duration(sec=3))]))   # 3 s of holding still
        arm = ActionClient(ros_node, FollowJointTrajectory, ARM_ACTION)
        assert sorted(_two_at_once(ros_node, arm, hold)) == [False, True]

        gripper = ActionClient(ros_node, GripperCommand, GRIPPER_ACTION)
        opened = GripperCommand.Goal()
        opened.command.position = STROKE
        assert gripper.wait_for_server(timeout_sec=60.0)
        send = gripper.send_goal_async(opened)
        assert spin_until(ros_node, send.done, 30.0) and send.result().accepted
        result = send.result().get_result_async()
        assert spin_until(ros_node, result.done, 30.0)
        close = GripperCommand.Goal()
        close.command.position, close.command.max_effort = 0.0, 0.0   # from open: most of a second
        assert sorted(_two_at_once(ros_node, gripper, close)) == [False, True]
    finally:
        sim.stop()


def test_acceptance_itself_takes_the_slot(ros_domain):
    """The window, without a race: goal requests answered back to back, before any execution has
    started (a multi-threaded executor may run the second goal callback before the first goal's
    execute callback): the second is REJECTED on every single-goal server."""
    import rclpy
    from rclpy.action import GoalResponse

    from gpnet_ros.nodes.sim_robot import SimRobot
    from gpnet_ros.nodes.ur5_executor import UR5Executor

    rclpy.init(domain_id=ros_domain)
    try:
        for make, callbacks in ((UR5Executor, ("_on_goal",)), (SimRobot, ("_on_goal", "_on_gripper_goal"))):
            node = make()
            try:
                for name in callbacks:
                    answer = getattr(node, name)
                    assert [answer(None), answer(None)] == [GoalResponse.ACCEPT, GoalResponse.REJECT], (make, name)
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown()
