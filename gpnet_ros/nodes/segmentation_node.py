"""segmentation_node: scene cloud -> table plane + the target object's points.

Subscribes /camera/points (sensor_msgs/PointCloud2, sensor-data QoS). For each cloud (newest
first; clouds arriving while one is processed replace each other) it runs the ROS-free
``gpnet_ros.segmentation.tabletop.segment_tabletop`` and publishes, in the cloud's frame and
stamp:
  /object_points  sensor_msgs/PointCloud2   the target object's points (empty when none)
  /objects        gpnet_msgs/SegmentedObjectArray  every object found (id, centroid, box, height,
                  its points, and their indices in the input cloud) and which one is the target;
                  published first (grasp_server's "any object" mode plans on it)
  /obstacle_points sensor_msgs/PointCloud2  the other objects' points (empty when the target is
                  alone), published just before /object_points: grasp_server keeps its grasps clear
                  of them
  /table_plane    gpnet_msgs/TablePlane     latched; valid = false when no plane was found
  /diagnostics    diagnostic_msgs/DiagnosticArray  WARN with the reason for empty scenes, and for
                  objects that may be several touching ones (wider than one graspable object)
  ~/stats         diagnostic_msgs/DiagnosticArray  counts and latency percentiles (1 Hz)
Every segmentation parameter may be changed at run time (rejected with a reason when invalid).
"""
from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gpnet_msgs.msg import SegmentedObjectArray, TablePlane
from gpnet_ros.core.latency_stats import LatencyStats
from gpnet_ros.core.latest_worker import LatestWorker
from gpnet_ros.nodes.node_runner import LATCHED, StartupError, run_node
from gpnet_ros.ros.names import CAMERA_POINTS, DIAGNOSTICS, OBJECT_POINTS, OBJECTS, OBSTACLE_POINTS, STATS, TABLE_PLANE
from gpnet_ros.ros.parameters import Param, declare_parameters
from gpnet_ros.ros.pointcloud2 import CloudFormatError, cloud_to_xyz, xyz_to_cloud
from gpnet_ros.ros.segmentation_messages import diagnostics, to_object_array, to_table_plane
from gpnet_ros.segmentation.tabletop import SegmentationConfig, segment_tabletop

# parameter name -> (description, range (low, high) or None); defaults from SegmentationConfig
_PARAMS = {
    "voxel_size": ("voxel down-sampling size, m", (0.0005, 0.05)),
    "max_range": ("drop points farther than this from the frame origin (the sensor), m", (0.05, 20.0)),
    "crop_min": ("workspace box minimum corner [x, y, z] in the cloud frame, m", None),
    "crop_max": ("workspace box maximum corner [x, y, z] in the cloud frame, m", None),
    "plane_distance": ("RANSAC inlier distance and table clearance, m", (0.0005, 0.05)),
    "plane_iterations": ("RANSAC iterations", (10, 10000)),
    "min_plane_points": ("fewest inliers (down-sampled) that make a table", (3, 1000000)),
    "max_object_height": ("ignore points higher than this above the table, m", (0.01, 2.0)),
    "outlier_neighbours": ("statistical outlier removal: neighbours", (1, 200)),
    "outlier_std_ratio": ("statistical outlier removal: std ratio", (0.1, 10.0)),
    "cluster_eps": ("DBSCAN neighbourhood radius, m", (0.001, 0.2)),
    "cluster_min_points": ("DBSCAN minimum points per cluster", (1, 100000)),
    "sparse_core_points": ("when no cluster forms, DBSCAN again with core points of this many neighbours "
                           "(clusters still of cluster_min_points: thin objects lying down); 0: off", (0, 100000)),
    "target": ("which object is the target (on /object_points): 'largest', 'nearest' (to target_point), "
               "'nearest_camera' (to the frame origin: the sensor) or 'highest' (above the table)", None),
    "target_point": ("[x, y, z] in the cloud frame for target 'nearest', m", None),
    "full_resolution": ("publish the object at the input's resolution (else the voxel grid)", None),
    "split_touching": ("split clusters at sharply concave creases (touching objects; "
                       "gpnet_ros.segmentation.concave_split)", None),
    "split_concave_deg": ("a crease whose normals turn towards each other by more than this splits, degrees",
                          (1.0, 90.0)),
    "seed": ("RANSAC seed", (0, 2**31 - 1)),
}


NO_BOX = 1000.0  # crop_min/crop_max defaults: a box so large it keeps everything


def _ros_default(name: str, value):
    """SegmentationConfig defaults as ROS parameter values (tuples -> lists, no box -> a huge one)."""
    if value is None:
        return [-NO_BOX] * 3 if name == "crop_min" else [NO_BOX] * 3
    if isinstance(value, tuple):
        return [float(v) for v in value]
    return value


def parameters() -> list[Param]:
    """segmentation_node's parameters, defaults from SegmentationConfig (config/segmentation_node.yaml
    repeats them)."""
    defaults = SegmentationConfig()
    return [Param(name, _ros_default(name, getattr(defaults, name)), text, bounds)
            for name, (text, bounds) in _PARAMS.items()]


class SegmentationNode(Node):
    def __init__(self) -> None:
        super().__init__("segmentation_node")
        values = declare_parameters(self, parameters())
        try:
            self._config = self._config_from(dict(values))
        except ValueError as exc:
            raise StartupError(f"segmentation_node: {exc}") from exc
        self._lock = threading.Lock()
        self._stats = LatencyStats()
        self._pub_object = self.create_publisher(PointCloud2, OBJECT_POINTS, 10)
        self._pub_table = self.create_publisher(TablePlane, TABLE_PLANE, LATCHED)
        self._pub_objects = self.create_publisher(SegmentedObjectArray, OBJECTS, 10)
        self._pub_obstacles = self.create_publisher(PointCloud2, OBSTACLE_POINTS, 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._pub_stats = self.create_publisher(DiagnosticArray, STATS, 10)
        self._worker = LatestWorker(self._segment, name="segmentation-worker")  # counts clouds itself
        self.create_subscription(PointCloud2, CAMERA_POINTS, self._on_cloud, qos_profile_sensor_data,
                                 callback_group=ReentrantCallbackGroup())
        self.create_timer(1.0, self._publish_stats, callback_group=MutuallyExclusiveCallbackGroup())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(f"segmentation_node up, listening on {self.resolve_topic_name('camera/points')}")

    @staticmethod
    def _config_from(values: dict) -> SegmentationConfig:
        kw = {}
        for name, value in values.items():
            if name in ("crop_min", "crop_max", "target_point"):
                value = list(value) if value is not None else []
                if len(value) != 3:
                    raise ValueError(f"{name} must have 3 numbers, got {value}")
                else:
                    value = tuple(float(v) for v in value)
            kw[name] = value
        return SegmentationConfig(**kw)

    def _on_set_parameters(self, params) -> SetParametersResult:
        values = dataclasses.asdict(self._config)
        values.update({p.name: p.value for p in params if p.name in _PARAMS})
        try:
            config = self._config_from(values)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        with self._lock:
            self._config = config
        return SetParametersResult(successful=True)

    def _on_cloud(self, cloud: PointCloud2) -> None:
        self._worker.submit(cloud)

    def _segment(self, cloud: PointCloud2) -> None:
        t0 = time.perf_counter()
        header = cloud.header
        try:
            points = cloud_to_xyz(cloud, drop_nan=False)   # row-major: /objects' indices are cloud indices
        except CloudFormatError as exc:
            self._report(header, "error", f"bad cloud: {exc}", {})
            self._pub_objects.publish(to_object_array([], -1, self._config.target, header))
            self._pub_obstacles.publish(xyz_to_cloud(np.zeros((0, 3)), header))
            self._pub_object.publish(xyz_to_cloud(np.zeros((0, 3)), header))
            return
        with self._lock:
            config = self._config
        seg = segment_tabletop(points, config)
        self._pub_table.publish(to_table_plane(seg.plane, seg.object_base, header))
        others = [o.points for o in seg.objects if o.id != seg.target_id]
        self._pub_objects.publish(to_object_array(seg.objects, seg.target_id, config.target, header))
        self._pub_obstacles.publish(xyz_to_cloud(np.concatenate(others) if others else np.zeros((0, 3)), header))
        self._pub_object.publish(xyz_to_cloud(seg.object_points, header))
        elapsed = time.perf_counter() - t0
        self._stats.record(elapsed)
        self._stats.count("objects_found" if seg.ok else "empty_scenes")
        values = {"input_points": seg.input_points, "object_points": len(seg.object_points), "clusters": seg.clusters,
                  "objects": len(seg.objects), "target_id": seg.target_id,
                  **{f"{k}_ms": round(v * 1e3, 1) for k, v in seg.timings_s.items()}}
        if seg.ok and seg.warnings:   # objects found, but some may be several touching ones
            self._report(header, "warn", "; ".join(seg.warnings), values)
            self.get_logger().warning("; ".join(seg.warnings), throttle_duration_sec=10.0)
        elif seg.ok:
            self._report(header, "ok", "object found", values)
            self.get_logger().debug(f"object of {len(seg.object_points)} points in {elapsed * 1e3:.0f} ms")
        else:
            self._report(header, "warn", seg.reason, values)
            self.get_logger().warning(f"empty scene: {seg.status.value}: {seg.reason}")

    def _report(self, header: Header, level: str, message: str, values: dict) -> None:
        self._pub_diag.publish(diagnostics(self.get_name(), level, message, values, header))

    def _publish_stats(self) -> None:
        header = Header(stamp=self.get_clock().now().to_msg())
        counts = self._worker.state().counters("clouds")  # received = answered + dropped + in flight
        self._pub_stats.publish(diagnostics(self.get_name(), "ok", "segmentation statistics",
                                            {**counts, **self._stats.snapshot()}, header))

    def destroy_node(self) -> None:
        self._worker.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SegmentationNode, args, threads=3)


if __name__ == "__main__":
    raise SystemExit(main())
