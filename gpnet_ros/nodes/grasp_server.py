"""grasp_server: plans 6-DOF grasps for the segmented object cloud on /object_points.

Publishes, best first, with the input cloud's stamp, in ``target_frame`` (e.g. base_link:
grasps transformed with tf, /tf and /tf_static) or, when that is '', in the cloud's frame:
  /grasps            geometry_msgs/PoseArray (grasp frames: the centre between the pads)
  /grasps/tool0      geometry_msgs/PoseArray (the arm's tool0 pose for each grasp: MoveIt / IK targets)
  /grasps/pre_grasp  geometry_msgs/PoseArray (tool0 backed off by approach_distance along -approach)
  /grasps/scored     gpnet_msgs/GraspArray   (scores, widths, contacts, pitch, tool0 and pre-grasp poses)
  /grasps/markers    visualization_msgs/MarkerArray
  ~/stats          diagnostic_msgs/DiagnosticArray (counts, latency percentiles; 1 Hz)
  /diagnostics     diagnostic_msgs/DiagnosticArray per cloud (status, reason, stage timings in ms;
                   header = the cloud's)
and serves ~/plan_grasps (gpnet_msgs/srv/PlanGrasps) on demand: for a given object cloud, or in
the newest scene from segmentation_node (/objects) for the object with an id, the object nearest
a point, or any object; and /grasp_planning (moveit_msgs/srv/GraspPlanning, for MoveIt clients:
``_grasp_planning``, docs/INTERFACES.md) in the newest scene, answered with moveit_msgs/Grasp's.

``plan_for`` 'target' (the default) plans for /object_points, segmentation_node's target; 'any'
plans for every object of each /objects message (gpnet_msgs/SegmentedObjectArray), each with
the other objects as obstacles, and publishes the best grasps over all of them. Every grasp
carries the id of its object (Grasp.object_id; -1 when no /objects message of that stamp came).

The object frame is built from the latest /table_plane (gpnet_msgs/TablePlane, latched, from
segmentation_node) when it is in the cloud's frame, else from the ``table_height`` parameter
(a z-up cloud frame). With ``avoid_obstacles``, grasps whose open gripper would hold points of
the cloud's /obstacle_points (segmentation_node: the other objects on the table, same stamp)
are dropped, so the grasps are collision-free in the scene, not only on the object. Clouds
are planned on one worker thread, newest first: a cloud that
arrives while another is being planned replaces any cloud still waiting (counted as dropped),
so a slow planner never builds a backlog and never blocks the executor.

Planning itself lives in the ROS-free core (gpnet_ros.planning); this node only converts
messages at the boundary. Bad input never stops the node: it answers with an empty result and
a reason. A ~/plan_grasps request whose table plane is marked valid must give it in the cloud's
frame with 4 finite coefficients and a non-zero normal, else it is answered STATUS_BAD_FORMAT
(not silently replaced by another table). Parameters out of their ranges are refused (rclpy
checks the descriptors' ranges and types); stats_period is read at start-up, so read-only. A
missing transform to target_frame (after tf_timeout s) is a warning and an empty answer with
the reason (STATUS_NO_TRANSFORM), never a crash.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from moveit_msgs.msg import MoveItErrorCodes
from moveit_msgs.srv import GraspPlanning
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from gpnet_msgs.msg import GraspArray, SegmentedObjectArray, TablePlane
from gpnet_msgs.srv import PlanGrasps
from gpnet_ros.core.grasp_set import GraspSet
from gpnet_ros.core.latency_stats import LatencyStats
from gpnet_ros.core.latest_worker import LatestWorker
from gpnet_ros.core.recent_cache import RecentByKey
from gpnet_ros.gripper.spec import STROKE
from gpnet_ros.nodes.node_runner import LATCHED, StartupError, run_node
from gpnet_ros.planning.nms import NMS_ANGLE_DEG, NMS_DISTANCE
from gpnet_ros.planning.registry import PlanRequest, PlanStatus, available_planners, plan_grasps
from gpnet_ros.planning.scene import SceneObjectPoints, plan_scene
from gpnet_ros.ros.grasp_messages import (
    APPROACH_DISTANCE,
    TCP_OFFSET,
    to_grasp_array,
    to_markers,
    to_pose_array,
    to_tool0_pose_array,
)
from gpnet_ros.ros.moveit_messages import MoveItGraspConfig, to_moveit_grasps
from gpnet_ros.ros.names import (
    DIAGNOSTICS,
    GRASP_PLANNING,
    GRASPS,
    GRASPS_MARKERS,
    GRASPS_PRE_GRASP,
    GRASPS_SCORED,
    GRASPS_TOOL0,
    OBJECT_POINTS,
    OBJECTS,
    OBSTACLE_POINTS,
    STATS,
    TABLE_PLANE,
)
from gpnet_ros.ros.parameters import Param, declare_parameters
from gpnet_ros.ros.pointcloud2 import CloudFormatError, cloud_to_xyz
from gpnet_ros.ros.scene_messages import box_of_collision_object, unsupported_shapes
from gpnet_ros.ros.segmentation_messages import diagnostics, from_table_plane
from gpnet_ros.ros.tf_buffer import TfBuffer, TransformLookupError
from gpnet_ros.segmentation.scene_objects import TABLE_ID, box_volume_points

_STATUS_CODES = {
    PlanStatus.OK: PlanGrasps.Response.STATUS_OK,
    PlanStatus.EMPTY_INPUT: PlanGrasps.Response.STATUS_EMPTY_INPUT,
    PlanStatus.BAD_FORMAT: PlanGrasps.Response.STATUS_BAD_FORMAT,
    PlanStatus.OUT_OF_WORKSPACE: PlanGrasps.Response.STATUS_OUT_OF_WORKSPACE,
    PlanStatus.NO_GRASPS: PlanGrasps.Response.STATUS_NO_GRASPS,
    PlanStatus.INTERNAL_ERROR: PlanGrasps.Response.STATUS_INTERNAL_ERROR,
    PlanStatus.NO_TRANSFORM: PlanGrasps.Response.STATUS_NO_TRANSFORM,
}
DEVICES = ("cpu", "cuda", "auto")
PLAN_FOR = ("target", "any")


@dataclass
class _Planned:
    """One planning answer: grasps in the output frame with their object ids, status, message,
    seconds, planner name, stage timings (ms), where the table and the obstacles came from, and
    the seed the planner sampled with."""

    grasps: GraspSet
    status: PlanStatus
    message: str
    elapsed: float = 0.0
    name: str = ""
    timings: dict = field(default_factory=dict)
    sources: dict = field(default_factory=dict)
    object_ids: np.ndarray | int = -1
    seed: int = 0


def parameters() -> list[Param]:
    """grasp_server's parameters with their defaults (config/grasp_server.yaml repeats them)."""
    return [
        Param("planner", "gpnet", f"planner name, one of {sorted(available_planners())}; may be changed at "
              "run time"),
        Param("model_path", "", "GPNet checkpoint for the gpnet planners ('' = the installed shipped model); may "
              "be changed at run time (a file that does not load is refused, the running planner stays)"),
        Param("device", "cpu", "torch device of the GPNet planners: cpu, cuda or auto (cuda when available)",
              read_only=True),
        Param("max_grasps", PlanRequest.max_grasps, "publish at most this many grasps (best first)", (1, 1000)),
        Param("nms_distance", NMS_DISTANCE, "NMS: a grasp within this distance (m) and nms_angle_deg of a better "
              "one is dropped (the paper's 4 cm; clutter removal uses 0.02 so that the executor has alternatives)",
              (0.0, 1.0)),
        Param("nms_angle_deg", NMS_ANGLE_DEG, "NMS angle, degrees (the paper's 60; clutter removal uses 30)",
              (0.0, 180.0)),
        Param("table_height", PlanRequest.table_height, "table surface z in a z-up cloud frame, metres (used "
              "without a /table_plane in that frame)", (-10.0, 10.0)),
        Param("use_table_plane", True, "build the object frame from /table_plane when it is in the cloud's frame"),
        Param("table_wait", 0.5, "seconds a cloud waits for the /table_plane with its own stamp (when that topic "
              "has a publisher) before the latest plane in its frame is used", (0.0, 10.0)),
        Param("seed", PlanRequest.seed, "seed of sampling planners", (0, 2**31 - 1)),
        Param("sensor_at_cloud_origin", True, "the cloud's frame is the depth camera's own (its origin is the "
              "sensor, as for a camera's cloud and segmentation_node's): the gripper checks then also keep the "
              "fingers out of the space the object hides from the camera (plan_for 'target'); false for clouds "
              "in a world or robot frame"),
        Param("avoid_obstacles", True, "drop grasps whose gripper would hit /obstacle_points (the other "
              "objects of the scene, with the cloud's stamp; waited for up to table_wait s when that topic has "
              "a publisher)"),
        Param("plan_for", "target", "'target': plan for /object_points (segmentation_node's target); 'any': "
              "for every object of /objects, the best grasps over all of them"),
        Param("target_frame", "", "publish grasps in this frame (e.g. base_link), transformed with tf; '' = the "
              "cloud's frame"),
        Param("tf_timeout", 0.5, "seconds to wait for the transform to target_frame", (0.0, 30.0)),
        Param("tcp_offset", TCP_OFFSET, "distance from tool0 to the grasp frame along the approach, m (2F-85 on a "
              "UR flange: 0.14)", (0.0, 1.0)),
        Param("approach_distance", APPROACH_DISTANCE, "pre-grasp back-off along -approach, m", (0.0, 1.0)),
        Param("stats_period", 1.0, "seconds between ~/stats messages (read at start-up)", (0.05, 60.0),
              read_only=True),
        *moveit_parameters(),
    ]


def moveit_parameters() -> list[Param]:
    """The parameters of the GraspPlanning service's answer (moveit_msgs/Grasp)."""
    d = MoveItGraspConfig(tcp_offset=TCP_OFFSET)
    return [
        Param("approach_min_distance", d.approach_min_distance, "GraspPlanning: least approach, m (the desired "
              "one is approach_distance)", (0.0, 1.0)),
        Param("retreat_distance", d.retreat_distance, "GraspPlanning: retreat against gravity after the grasp, m",
              (0.0, 1.0)),
        Param("retreat_min_distance", d.retreat_min_distance, "GraspPlanning: least retreat, m", (0.0, 1.0)),
        Param("gripper.joint_names", list(d.joint_names), "GraspPlanning: the gripper's finger joint(s) in "
              "MoveIt's robot model, for pre_grasp_posture / grasp_posture"),
        Param("gripper.position_open", d.position_open, "finger joint position of the fully open 2F-85 (as "
              "ur5_executor's; ros2_robotiq_gripper's knuckle: its own values)", (-10.0, 10.0)),
        Param("gripper.position_closed", d.position_closed, "finger joint position of the closed 2F-85",
              (-10.0, 10.0)),
        Param("open_margin", d.open_margin, "GraspPlanning: pre_grasp_posture opens to the grasp's width plus "
              "this, m", (0.0, STROKE)),
        Param("grasp_effort", d.effort, "GraspPlanning: grasp_posture effort and max_contact_force, N",
              (0.0, 1000.0)),
        Param("target_max_distance", 0.10, "GraspPlanning: a target pose farther than this from every object's "
              "centroid names no object, m", (0.0, 10.0)),
    ]


def stamp_key(header: Header) -> tuple[str, int, int]:
    """(frame, sec, nanosec): what a cloud and the messages segmentation published with it share."""
    return header.frame_id, header.stamp.sec, header.stamp.nanosec


class GraspServer(Node):
    def __init__(self) -> None:
        super().__init__("grasp_server")
        self._planner_names = sorted(available_planners())
        self._p = declare_parameters(self, parameters())
        device = self._p["device"]
        if device not in DEVICES:
            raise StartupError(f"grasp_server: device must be one of {DEVICES}, got '{device}'")
        self._device = device
        self._factories = available_planners(self._p["model_path"] or None, device)
        self._plan_lock = threading.Lock()
        self._planner_name, self._planner = self._load(self._p["planner"], StartupError)
        # what segmentation_node published, by (frame, stamp): a cloud is planned with its own stamp's
        self._tables: RecentByKey[TablePlane] = RecentByKey()
        self._obstacles: RecentByKey[PointCloud2] = RecentByKey()
        self._scenes: RecentByKey[SegmentedObjectArray] = RecentByKey()
        if self._p["plan_for"] not in PLAN_FOR:
            raise StartupError(f"grasp_server: plan_for must be one of {PLAN_FOR}, "
                               f"got '{self._p['plan_for']}'")
        self._stats = LatencyStats()

        self._pub_poses = self.create_publisher(PoseArray, GRASPS, 10)
        self._pub_tool0 = self.create_publisher(PoseArray, GRASPS_TOOL0, 10)
        self._pub_pre = self.create_publisher(PoseArray, GRASPS_PRE_GRASP, 10)
        self._pub_scored = self.create_publisher(GraspArray, GRASPS_SCORED, 10)
        self._pub_markers = self.create_publisher(MarkerArray, GRASPS_MARKERS, 10)
        self._pub_stats = self.create_publisher(DiagnosticArray, STATS, 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._worker = LatestWorker(self._on_cloud_worker, name="grasp_server-planner")  # counts clouds itself
        group = ReentrantCallbackGroup()
        self._tf: TfBuffer | None = None   # subscribed on first use: /tf costs CPU at every message
        self._tf_group = group
        self.create_subscription(PointCloud2, OBJECT_POINTS, self._on_cloud, qos_profile_sensor_data,
                                 callback_group=group)
        self.create_subscription(TablePlane, TABLE_PLANE, self._on_table, LATCHED, callback_group=group)
        self._table_topic = self.resolve_topic_name(TABLE_PLANE)
        self.create_subscription(PointCloud2, OBSTACLE_POINTS, self._on_obstacles, 10, callback_group=group)
        self._obstacle_topic = self.resolve_topic_name(OBSTACLE_POINTS)
        self.create_subscription(SegmentedObjectArray, OBJECTS, self._on_objects, 10, callback_group=group)
        self.create_service(PlanGrasps, "~/plan_grasps", self._on_service, callback_group=group)
        self.create_service(GraspPlanning, GRASP_PLANNING, self._on_grasp_planning, callback_group=group)
        self.create_timer(float(self._p["stats_period"]), self._publish_stats,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(f"grasp_server up: planner '{self._planner_name}', listening on "
                               f"{self.resolve_topic_name('object_points')}")

    # -- planners ------------------------------------------------------------------------
    def _load(self, name: str, error=ValueError):
        if name not in self._factories:
            raise error(f"grasp_server: unknown planner '{name}'; available: {self._planner_names}")
        try:
            return name, self._factories[name]()
        except Exception as exc:  # missing / broken checkpoint, missing dependency
            raise error(f"grasp_server: planner '{name}' failed to load: {exc}") from exc

    def _on_set_parameters(self, params) -> SetParametersResult:
        """A new planner and/or model_path is loaded first and swapped in only when it loaded:
        a refused change leaves the running planner serving."""
        for p in params:
            if p.name == "plan_for" and p.value not in PLAN_FOR:
                return SetParametersResult(successful=False, reason=f"plan_for must be one of {PLAN_FOR}")
        changes = {p.name: p.value for p in params if p.name in ("planner", "model_path")}
        if not changes:
            return SetParametersResult(successful=True)
        if not all(isinstance(v, str) for v in changes.values()):
            return SetParametersResult(successful=False, reason="planner and model_path must be strings")
        factories, loaded = self._factories, {}
        if "model_path" in changes:
            path = changes["model_path"]
            if path and not Path(path).is_file():
                return SetParametersResult(successful=False, reason=f"model_path: no such file '{path}'")
            factories = available_planners(path or None, self._device)
            try:  # a model that does not load is refused now, not at the next switch to it
                loaded["gpnet"] = factories["gpnet"]()
            except Exception as exc:
                return SetParametersResult(successful=False, reason=f"model_path '{path}' does not load: {exc}")
        name = changes.get("planner", self._planner_name)
        if name not in factories:
            return SetParametersResult(successful=False, reason=f"grasp_server: unknown planner '{name}'; "
                                                                f"available: {self._planner_names}")
        if "planner" in changes or name.startswith("gpnet"):
            try:
                planner = loaded.get(name) or factories[name]()
            except Exception as exc:  # missing / broken checkpoint, missing dependency
                return SetParametersResult(successful=False,
                                           reason=f"grasp_server: planner '{name}' failed to load: {exc}")
        else:
            planner = self._planner  # a new model for a planner that does not use one
        with self._plan_lock:
            self._factories, self._planner_name, self._planner = factories, name, planner
        self.get_logger().info(f"planner '{name}'" + (f", model '{changes['model_path'] or 'shipped'}'"
                                                      if "model_path" in changes else ""))
        return SetParametersResult(successful=True)

    # -- planning ------------------------------------------------------------------------
    def _table_for(self, header: Header, override: TablePlane | None = None, wait: bool = False):
        """(the plane (4,) to build the object frame from, or None (then ``table_height``); where
        it came from: "request", "plane of this cloud", "latest plane" or "table_height")."""
        if override is not None and override.header.frame_id == header.frame_id:
            parsed = from_table_plane(override)
            if parsed is not None:
                return parsed[0], "request"
        if not self._p["use_table_plane"]:
            return None, "table_height"

        # this cloud's own plane, even when a newer one came in meanwhile; else the newest
        msg = self._recent_for(self._tables, self._table_topic, header, wait)
        if msg is None:
            msg = self._tables.latest()
        if msg is not None and msg.header.frame_id == header.frame_id:
            parsed = from_table_plane(msg)
            if parsed is not None:
                return parsed[0], "plane of this cloud" if msg.header.stamp == header.stamp else "latest plane"
        return None, "table_height"

    def _obstacles_for(self, header: Header, wait: bool) -> tuple[np.ndarray | None, str]:
        """(the other objects' points (K, 3) for this cloud, or None; where they came from)."""
        if not self._p["avoid_obstacles"]:
            return None, "off"
        msg = self._recent_for(self._obstacles, self._obstacle_topic, header, wait)
        if msg is None:
            return None, "none for this cloud"
        try:
            points = cloud_to_xyz(msg)
        except CloudFormatError as exc:
            return None, f"unreadable: {exc}"
        return points, f"{len(points)} points"

    def _on_obstacles(self, msg: PointCloud2) -> None:
        self._obstacles.put(stamp_key(msg.header), msg)

    def _recent_for(self, store: RecentByKey, topic: str, header: Header, wait: bool):
        """The message of ``store`` with this cloud's frame and stamp, or None. With ``wait``
        and a publisher on ``topic``, waited for up to ``table_wait`` s (segmentation_node
        publishes the plane and the obstacles just before the object cloud)."""
        timeout = float(self._p["table_wait"])
        waits = wait and timeout > 0 and self.count_publishers(topic) > 0
        return store.get(stamp_key(header), timeout if waits else 0.0)

    def _to_target(self, grasps: GraspSet, cloud_frame: str):
        """(grasps in target_frame (or the cloud's when it is ''), "") or (empty, why)."""
        target = str(self._p["target_frame"]).lstrip("/")
        if not target or target == cloud_frame:
            return grasps, ""
        try:
            if self._tf is None:
                self._tf = TfBuffer(self, callback_group=self._tf_group)
            T = self._tf.lookup(target, cloud_frame, max(float(self._p["tf_timeout"]), 0.0))
        except TransformLookupError as exc:
            return GraspSet.empty(target), f"no transform from '{cloud_frame}' to target_frame '{target}': {exc}"
        return grasps.transformed(T, target), ""

    def out_header(self, cloud_header: Header) -> Header:
        """The header grasps are published with: the cloud's stamp, target_frame or the cloud's frame."""
        target = str(self._p["target_frame"]).lstrip("/")
        return Header(stamp=cloud_header.stamp, frame_id=target or cloud_header.frame_id)

    def _messages(self, planned: _Planned, header: Header) -> GraspArray:
        return to_grasp_array(planned.grasps, header, planned.name, planned.elapsed,
                              float(self._p["tcp_offset"]),
                              float(self._p["approach_distance"]), planned.object_ids, planned.seed)

    def _plan(self, cloud: PointCloud2, max_grasps: int, table: TablePlane | None = None,
              wait: bool = False) -> _Planned:
        """Grasps for one object cloud (the object's id from the /objects of its stamp)."""
        t0 = time.perf_counter()
        try:
            points = cloud_to_xyz(cloud)
        except CloudFormatError as exc:
            return _Planned(GraspSet.empty(cloud.header.frame_id), PlanStatus.BAD_FORMAT, str(exc),
                            time.perf_counter() - t0)
        t1 = time.perf_counter()
        plane, table_source = self._table_for(cloud.header, table, wait)
        obstacles, obstacle_source = self._obstacles_for(cloud.header, wait)
        nms_distance, nms_angle = self._nms()
        request = PlanRequest(points=points, table_height=float(self._p["table_height"]),
                              table_plane=plane, obstacles=obstacles,
                              max_grasps=max_grasps or int(self._p["max_grasps"]),
                              frame=cloud.header.frame_id, seed=int(self._p["seed"]),
                              nms_distance=nms_distance, nms_angle=nms_angle,
                              viewpoint=np.zeros(3) if self._p["sensor_at_cloud_origin"] else None)
        t2 = time.perf_counter()
        with self._plan_lock:
            name = self._planner_name
            result = plan_grasps(self._planner, request)
        # a topic cloud is segmentation_node's target of the /objects with its stamp (published before it)
        scene = self._scenes.get(stamp_key(cloud.header)) if wait else None
        planned = _Planned(result.grasps, result.status, result.message, name=name,
                           object_ids=scene.target_id if scene is not None else -1,
                           sources={"table": table_source, "obstacles": obstacle_source}, seed=request.seed)
        return self._finish(planned, cloud.header.frame_id, t0,
                            {"decode_ms": (t1 - t0) * 1e3, "table_wait_ms": (t2 - t1) * 1e3,
                             **{f"{k}_ms": v * 1e3 for k, v in result.timings_s.items()},
                             **{f"planner_{k}_ms": v * 1e3 for k, v in result.planner_stats.items()
                                if isinstance(v, float)}})

    def _nms(self) -> tuple[float, float]:
        """(NMS distance m, angle rad) from the parameters."""
        return (float(self._p["nms_distance"]),
                float(np.deg2rad(self._p["nms_angle_deg"])))

    def _plan_in_scene(self, scene: SegmentedObjectArray, max_grasps: int, ids: list[int] | None = None,
                       wait: bool = False) -> _Planned:
        """Grasps for the objects ``ids`` of ``scene`` (default: all), each with the other
        objects as obstacles, best first over all of them."""
        t0 = time.perf_counter()
        frame = scene.header.frame_id
        try:
            objects = [SceneObjectPoints(int(o.id), cloud_to_xyz(o.points)) for o in scene.objects]
        except CloudFormatError as exc:
            return _Planned(GraspSet.empty(frame), PlanStatus.BAD_FORMAT, f"object points: {exc}",
                            time.perf_counter() - t0)
        if not objects:
            return _Planned(GraspSet.empty(frame), PlanStatus.EMPTY_INPUT, "segmentation found no object in the "
                            "scene", time.perf_counter() - t0, self._planner_name)
        t1 = time.perf_counter()
        plane, table_source = self._table_for(scene.header, None, wait)
        k = max_grasps or int(self._p["max_grasps"])
        with self._plan_lock:
            name = self._planner_name
            # no viewpoint: in the clutter protocol the occlusion check did not help (docs/DESIGN_NOTES.md)
            seed = int(self._p["seed"])
            plan = plan_scene(self._planner, objects, plane, frame, k, seed,
                              float(self._p["table_height"]), ids, *self._nms())
        planned = _Planned(plan.grasps.top(k), plan.status, plan.message, name=name, object_ids=plan.object_ids[:k],
                           sources={"table": table_source, "obstacles": f"{len(objects) - 1} other objects",
                                    "objects": len(objects)}, seed=seed)
        return self._finish(planned, frame, t0, {"decode_ms": (t1 - t0) * 1e3})

    def _finish(self, planned: _Planned, frame: str, t0: float, timings: dict) -> _Planned:
        """Move OK grasps to target_frame, count, time."""
        if planned.status is PlanStatus.OK:
            planned.grasps, why = self._to_target(planned.grasps, frame)
            if why:
                planned.status, planned.message = PlanStatus.NO_TRANSFORM, why
        planned.elapsed = time.perf_counter() - t0
        self._stats.record(planned.elapsed)
        self._stats.count("plans_ok" if planned.status is PlanStatus.OK else "plans_empty")
        planned.timings = {**timings, "total_ms": planned.elapsed * 1e3}
        return planned

    def _on_cloud(self, cloud: PointCloud2) -> None:
        if self._p["plan_for"] == "target":
            self._worker.submit(cloud)

    def _on_objects(self, msg: SegmentedObjectArray) -> None:
        self._scenes.put(stamp_key(msg.header), msg)
        if self._p["plan_for"] == "any":
            self._worker.submit(msg)

    def _on_table(self, msg: TablePlane) -> None:
        self._tables.put(stamp_key(msg.header), msg)

    def _on_cloud_worker(self, msg) -> None:
        """Plan for one /object_points cloud or one /objects scene and publish the answer."""
        if isinstance(msg, SegmentedObjectArray):
            planned = self._plan_in_scene(msg, 0, wait=True)
        else:
            planned = self._plan(msg, 0, wait=True)
        grasps, status = planned.grasps, planned.status
        stamp = f"{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}"
        if status is not PlanStatus.OK:
            self.get_logger().warning(f"no grasps for cloud at {stamp}: {planned.message}")
        self.get_logger().info(f"{len(grasps)} grasps in {planned.elapsed * 1e3:.0f} ms ({planned.name})")
        header = self.out_header(msg.header)
        tcp = float(self._p["tcp_offset"])
        self._pub_poses.publish(to_pose_array(grasps, header))
        self._pub_tool0.publish(to_tool0_pose_array(grasps, header, tcp))
        self._pub_pre.publish(to_tool0_pose_array(grasps, header, tcp,
                                                  float(self._p["approach_distance"])))
        self._pub_scored.publish(self._messages(planned, header))
        self._pub_markers.publish(to_markers(grasps, header))
        values = {"planner": planned.name, "status": status.value, "grasps": len(grasps), **planned.sources,
                  **{k: round(v, 2) for k, v in planned.timings.items()}}
        level = "ok" if status is PlanStatus.OK else "warn"
        self._pub_diag.publish(diagnostics(self.get_name(), level, planned.message or "grasps planned", values,
                                           msg.header))

    @staticmethod
    def table_problem(table: TablePlane, frame: str) -> str:
        """Why a request's table plane (marked valid) cannot be used for a cloud in ``frame``, or ""."""
        if table.header.frame_id != frame:
            return (f"table plane is in frame '{table.header.frame_id}' but the cloud is in '{frame}': "
                    "give the plane in the cloud's frame (or valid = false)")
        if from_table_plane(table) is None:
            coefficients = [float(v) for v in table.coefficients]
            return f"table plane must be 4 finite coefficients with a non-zero normal, got {coefficients}"
        return ""

    def _service_scene(self, request: PlanGrasps.Request) -> tuple[_Planned | None, Header]:
        """For a request by object id, point or any object: the answer from the newest scene
        (None when the request is for its cloud), and the header to answer with."""
        req = PlanGrasps.Request
        if request.target == req.TARGET_CLOUD:
            return None, request.cloud.header
        scene = self._scenes.latest()
        if request.target not in (req.TARGET_ID, req.TARGET_POINT, req.TARGET_ANY):
            why = f"unknown target {request.target} (0 cloud, 1 id, 2 point, 3 any)"
        elif scene is None:
            why = "no scene yet: plan by id, point or any object needs /objects from segmentation_node"
        else:
            why = ""
        if why:
            return _Planned(GraspSet.empty(request.cloud.header.frame_id), PlanStatus.BAD_FORMAT, why), \
                request.cloud.header
        ids = None
        if request.target == req.TARGET_ID:
            ids = [int(request.object_id)]
            if ids[0] not in [o.id for o in scene.objects]:
                return _Planned(GraspSet.empty(scene.header.frame_id), PlanStatus.EMPTY_INPUT,
                                f"no object with id {ids[0]} in the scene (ids: {[o.id for o in scene.objects]})"), \
                    scene.header
        elif request.target == req.TARGET_POINT and scene.objects:
            p = np.array([request.point.x, request.point.y, request.point.z])
            centroids = np.array([[o.centroid.x, o.centroid.y, o.centroid.z] for o in scene.objects])
            ids = [int(scene.objects[int(np.argmin(np.linalg.norm(centroids - p, axis=1)))].id)]
        return self._plan_in_scene(scene, int(request.max_grasps), ids), scene.header

    def _on_service(self, request: PlanGrasps.Request, response: PlanGrasps.Response) -> PlanGrasps.Response:
        self._stats.count("service_calls")
        header = request.cloud.header
        try:
            planned, header = self._service_scene(request)
            if planned is None:
                table = request.table if request.table.valid else None
                why = self.table_problem(table, header.frame_id) if table is not None else ""
                planned = (_Planned(GraspSet.empty(header.frame_id), PlanStatus.BAD_FORMAT, why) if why
                           else self._plan(request.cloud, int(request.max_grasps), table))
        except Exception as exc:  # an unexpected failure answers the caller; the node keeps serving
            self.get_logger().error(f"plan_grasps failed: {exc!r}")
            planned = _Planned(GraspSet.empty(header.frame_id), PlanStatus.INTERNAL_ERROR, f"internal error: {exc!r}")
        response.status = _STATUS_CODES[planned.status]
        response.message = planned.message
        response.grasps = self._messages(planned, self.out_header(header))
        return response

    # -- moveit_msgs/srv/GraspPlanning --------------------------------------------------------
    def _on_grasp_planning(self, request: GraspPlanning.Request,
                           response: GraspPlanning.Response) -> GraspPlanning.Response:
        self._stats.count("grasp_planning_calls")
        try:
            code, message, grasps = self._grasp_planning(request)
        except Exception as exc:  # an unexpected failure answers the caller; the node keeps serving
            self.get_logger().error(f"grasp_planning failed: {exc!r}")
            code, message, grasps = MoveItErrorCodes.FAILURE, f"internal error: {exc!r}", []
        response.grasps = grasps
        response.error_code = MoveItErrorCodes(val=code, message=message, source=self.get_name())
        if code != MoveItErrorCodes.SUCCESS:
            self.get_logger().warning(f"grasp_planning: {message}")
        return response

    def _grasp_planning(self, request: GraspPlanning.Request) -> tuple[int, str, list]:
        """(MoveItErrorCodes value, message, moveit_msgs/Grasp's). Codes: SUCCESS; UNABLE_TO_AQUIRE_
        SENSOR_DATA (no scene yet); INVALID_OBJECT_NAME (no object of that name, none near the
        target pose, a support surface that is not the table); INVALID_GOAL_CONSTRAINTS (a target
        pose that is not finite); FRAME_TRANSFORM_FAILURE (no transform for the target pose, the
        obstacles or target_frame); PLANNING_FAILED (the planner found no grasp, with its reason)."""
        E = MoveItErrorCodes
        scene = self._scenes.latest()
        if scene is None or not scene.objects:
            return E.UNABLE_TO_AQUIRE_SENSOR_DATA, ("no scene yet: segmentation_node has published no /objects"
                                                    if scene is None else "the newest scene has no object"), []
        frame = scene.header.frame_id
        for surface in request.support_surfaces:
            if surface not in ("", TABLE_ID):
                return E.INVALID_OBJECT_NAME, (f"support surface '{surface}' is not the table: only '{TABLE_ID}' "
                                               "(segmentation's plane) is known"), []
        code, why, ids = self._grasp_planning_targets(request.target, scene)
        if code != E.SUCCESS:
            return code, why, []
        extra, note = [], ""
        for obstacle in request.movable_obstacles:
            try:
                T = self._transform(frame, obstacle.header.frame_id or frame)
            except TransformLookupError as exc:
                return E.FRAME_TRANSFORM_FAILURE, (f"movable obstacle '{obstacle.id}': no transform from "
                                                   f"'{obstacle.header.frame_id}' to '{frame}': {exc}"), []
            try:
                boxes = box_of_collision_object(obstacle)
            except ValueError as exc:   # a zero or non-finite quaternion
                return E.FAILURE, f"movable obstacle '{obstacle.id}': {exc}", []
            for box in boxes:
                pts = box_volume_points(box)
                extra.append(pts @ T[:3, :3].T + T[:3, 3])
            other = unsupported_shapes(obstacle)
            if other:
                note = f"; {other} non-box shapes of movable obstacles were not used"
        try:
            objects = [SceneObjectPoints(int(o.id), cloud_to_xyz(o.points)) for o in scene.objects]
        except CloudFormatError as exc:
            return E.FAILURE, f"object points: {exc}", []
        plane, _ = self._table_for(scene.header)
        with self._plan_lock:
            plan = plan_scene(self._planner, objects, plane, frame, int(self._p["max_grasps"]), int(self._p["seed"]),
                              float(self._p["table_height"]), ids, *self._nms(),
                              viewpoint=np.zeros(3) if self._p["sensor_at_cloud_origin"] else None,
                              extra_obstacles=np.concatenate(extra) if extra else None)
        if len(plan.grasps) == 0:
            return E.PLANNING_FAILED, f"no grasps: {plan.message}", []
        best = int(plan.object_ids[0])
        keep = np.flatnonzero(plan.object_ids == best)   # one object: the named one, or the best one's
        grasps = plan.grasps.subset(keep)
        name = next((o.name or str(o.id)) for o in scene.objects if int(o.id) == best)
        grasps, why = self._to_target(grasps, frame)
        if why:
            return E.FRAME_TRANSFORM_FAILURE, why, []
        header = self.out_header(scene.header)
        up = np.array([0.0, 0.0, 1.0])
        if plane is not None:   # against gravity: the table's normal, in the output frame
            R = self._transform(header.frame_id, frame)[:3, :3]
            up = R @ (np.asarray(plane[:3]) / np.linalg.norm(plane[:3]))
        out = to_moveit_grasps(grasps, header, self._moveit_config(), up, name)
        return E.SUCCESS, f"{len(out)} grasps for '{name}'{note}", out

    def _grasp_planning_targets(self, target, scene: SegmentedObjectArray) -> tuple[int, str, list[int] | None]:
        """(code, why, the ids to plan for: None = every object) from a request's target."""
        E = MoveItErrorCodes
        names = [o.name or str(o.id) for o in scene.objects]
        if target.id:
            for o in scene.objects:
                if target.id in (o.name, str(o.id)):
                    return E.SUCCESS, "", [int(o.id)]
            return E.INVALID_OBJECT_NAME, f"no object '{target.id}' in the scene (objects: {names})", None
        p = target.pose.position
        position = np.array([p.x, p.y, p.z], dtype=float)
        q = target.pose.orientation
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite([q.x, q.y, q.z, q.w]))):
            return E.INVALID_GOAL_CONSTRAINTS, f"target pose is not finite: position {position.tolist()}", None
        if not target.header.frame_id and not position.any():
            return E.SUCCESS, "", None                     # no target: the object with the best grasp
        try:
            T = self._transform(scene.header.frame_id, target.header.frame_id or scene.header.frame_id)
        except TransformLookupError as exc:
            return E.FRAME_TRANSFORM_FAILURE, (f"target pose: no transform from '{target.header.frame_id}' to the "
                                               f"scene's frame '{scene.header.frame_id}': {exc}"), None
        at = T[:3, :3] @ position + T[:3, 3]
        centroids = np.array([[o.centroid.x, o.centroid.y, o.centroid.z] for o in scene.objects])
        d = np.linalg.norm(centroids - at, axis=1)
        k = int(np.argmin(d))
        if d[k] > float(self._p["target_max_distance"]):
            return E.INVALID_OBJECT_NAME, (f"no object within {self._p['target_max_distance']} m of the target "
                                           f"pose (nearest: '{names[k]}' at {d[k]:.3f} m)"), None
        return E.SUCCESS, "", [int(scene.objects[k].id)]

    def _transform(self, target: str, source: str) -> np.ndarray:
        """T_target_source from tf (identity for the same frame); raises TransformLookupError."""
        target, source = target.lstrip("/"), source.lstrip("/")
        if target == source:
            return np.eye(4)
        if self._tf is None:
            self._tf = TfBuffer(self, callback_group=self._tf_group)
        return self._tf.lookup(target, source, max(float(self._p["tf_timeout"]), 0.0))

    def _moveit_config(self) -> MoveItGraspConfig:
        p = self._p
        return MoveItGraspConfig(
            tcp_offset=float(p["tcp_offset"]), approach_distance=float(p["approach_distance"]),
            approach_min_distance=float(p["approach_min_distance"]), retreat_distance=float(p["retreat_distance"]),
            retreat_min_distance=float(p["retreat_min_distance"]),
            joint_names=tuple(str(n) for n in p["gripper.joint_names"]),
            position_open=float(p["gripper.position_open"]), position_closed=float(p["gripper.position_closed"]),
            open_margin=float(p["open_margin"]), effort=float(p["grasp_effort"]))

    def _publish_stats(self) -> None:
        counts = self._worker.state().counters("clouds")  # received = answered + dropped + in flight
        snap = {"planner": self._planner_name, **counts, **self._stats.snapshot()}
        header = Header(stamp=self.get_clock().now().to_msg())
        self._pub_stats.publish(diagnostics(self.get_name(), "ok", "grasp planning statistics", snap, header))

    def destroy_node(self) -> None:
        self._worker.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(GraspServer, args, threads=4)


if __name__ == "__main__":
    raise SystemExit(main())
