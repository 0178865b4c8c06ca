"""grasp_server: plans 6-DOF grasps for the segmented object cloud on /object_points.

Publishes, best first, in the input cloud's frame and stamp:
  /grasps          geometry_msgs/PoseArray
  /grasps/scored   gpnet_msgs/GraspArray   (scores, widths, contacts, pitch)
  /grasps/markers  visualization_msgs/MarkerArray
and serves ~/plan_grasps (gpnet_msgs/srv/PlanGrasps) on demand.

Planning itself lives in the ROS-free core (gpnet_ros.planning); this node only converts
messages at the boundary. Bad input never stops the node: it answers with an empty result and
a reason.
"""
from __future__ import annotations

import time

from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from gpnet_msgs.msg import GraspArray
from gpnet_msgs.srv import PlanGrasps
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.nodes.node_runner import StartupError, run_node
from gpnet_ros.planning.registry import PlanRequest, PlanStatus, available_planners, plan_grasps
from gpnet_ros.ros.grasp_messages import to_grasp_array, to_markers, to_pose_array
from gpnet_ros.ros.pointcloud2 import CloudFormatError, cloud_to_xyz

_STATUS_CODES = {
    PlanStatus.OK: PlanGrasps.Response.STATUS_OK,
    PlanStatus.EMPTY_INPUT: PlanGrasps.Response.STATUS_EMPTY_INPUT,
    PlanStatus.BAD_FORMAT: PlanGrasps.Response.STATUS_BAD_FORMAT,
    PlanStatus.OUT_OF_WORKSPACE: PlanGrasps.Response.STATUS_OUT_OF_WORKSPACE,
    PlanStatus.NO_GRASPS: PlanGrasps.Response.STATUS_NO_GRASPS,
    PlanStatus.INTERNAL_ERROR: PlanGrasps.Response.STATUS_INTERNAL_ERROR,
}


class GraspServer(Node):
    def __init__(self) -> None:
        super().__init__("grasp_server")
        planners = available_planners()
        self.declare_parameter("planner", "gpnet", ParameterDescriptor(
            description=f"planner name, one of {sorted(planners)}"))
        self.declare_parameter("max_grasps", 20, ParameterDescriptor(
            description="publish at most this many grasps (best first)"))
        self.declare_parameter("table_height", 0.0, ParameterDescriptor(
            description="table surface z in the cloud's frame, metres (used to build the object frame)"))
        self.declare_parameter("seed", 0, ParameterDescriptor(description="seed of sampling planners"))
        name = self.get_parameter("planner").value
        if name not in planners:
            raise StartupError(f"grasp_server: unknown planner '{name}'; available: {sorted(planners)}")
        try:
            self._planner = planners[name]()
        except Exception as exc:  # missing / broken checkpoint, missing dependency
            raise StartupError(f"grasp_server: planner '{name}' failed to load: {exc}") from exc
        self._planner_name = name

        self._pub_poses = self.create_publisher(PoseArray, "grasps", 10)
        self._pub_scored = self.create_publisher(GraspArray, "grasps/scored", 10)
        self._pub_markers = self.create_publisher(MarkerArray, "grasps/markers", 10)
        self._cloud_group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(PointCloud2, "object_points", self._on_cloud, qos_profile_sensor_data,
                                 callback_group=self._cloud_group)
        self.create_service(PlanGrasps, "~/plan_grasps", self._on_service, callback_group=ReentrantCallbackGroup())
        self.get_logger().info(f"grasp_server up: planner '{name}', listening on {self.resolve_topic_name('object_points')}")

    def _plan(self, cloud: PointCloud2, max_grasps: int):
        t0 = time.perf_counter()
        try:
            points = cloud_to_xyz(cloud)
        except CloudFormatError as exc:
            return GraspSet.empty(cloud.header.frame_id), PlanStatus.BAD_FORMAT, str(exc), time.perf_counter() - t0
        request = PlanRequest(points=points, table_height=float(self.get_parameter("table_height").value),
                              max_grasps=max_grasps or int(self.get_parameter("max_grasps").value),
                              frame=cloud.header.frame_id, seed=int(self.get_parameter("seed").value))
        result = plan_grasps(self._planner, request)
        return result.grasps, result.status, result.message, time.perf_counter() - t0

    def _publish(self, header: Header, grasps: GraspSet, elapsed: float) -> None:
        self._pub_poses.publish(to_pose_array(grasps, header))
        self._pub_scored.publish(to_grasp_array(grasps, header, self._planner_name, elapsed))
        self._pub_markers.publish(to_markers(grasps, header))

    def _on_cloud(self, cloud: PointCloud2) -> None:
        grasps, status, message, elapsed = self._plan(cloud, 0)
        if status is not PlanStatus.OK:
            self.get_logger().warning(f"no grasps for cloud at {cloud.header.stamp.sec}.{cloud.header.stamp.nanosec:09d}: {message}")
        self.get_logger().info(f"{len(grasps)} grasps in {elapsed * 1e3:.0f} ms")
        self._publish(cloud.header, grasps, elapsed)

    def _on_service(self, request: PlanGrasps.Request, response: PlanGrasps.Response) -> PlanGrasps.Response:
        grasps, status, message, elapsed = self._plan(request.cloud, int(request.max_grasps))
        response.status = _STATUS_CODES[status]
        response.message = message
        response.grasps = to_grasp_array(grasps, request.cloud.header, self._planner_name, elapsed)
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(GraspServer, args)


if __name__ == "__main__":
    raise SystemExit(main())
