"""viewer: a live 3D view of the grasp pipeline in Foxglove, over foxglove-sdk's WebSocket server.

  ros2 run gpnet_ros viewer                                   # serves ws://127.0.0.1:8765
  ros2 run gpnet_ros viewer --ros-args -p port:=0             # any free port (logged)
  ros2 run gpnet_ros viewer --ros-args -p host:=0.0.0.0 -p max_points:=50000

Open the view: in Foxglove (the desktop app, or app.foxglove.dev in a browser), Open connection
-> Foxglove WebSocket -> ws://127.0.0.1:8765 (the address this node logs at start-up:
"viewer: open ws://HOST:PORT in Foxglove"), then add a 3D panel and pick the display frame (e.g.
world or base_link). Forwarded, ROS topic -> Foxglove channel (Foxglove's well-known schemas,
protobuf-encoded by the SDK):

  camera/points   sensor_msgs/PointCloud2 (sensor QoS) -> /camera/points  foxglove.PointCloud (blue-grey)
  object_points   sensor_msgs/PointCloud2 (sensor QoS) -> /object_points  foxglove.PointCloud (orange)
  table_plane     gpnet_msgs/TablePlane (latched)      -> /table_plane    foxglove.SceneUpdate (a thin
                                                          translucent slab on the plane)
  grasps/scored   gpnet_msgs/GraspArray                -> /grasps         foxglove.SceneUpdate (one gripper
                  outline per grasp, entities grasp/0.. coloured red (low score) to green (high), grasp/0
                  thicker; entity "best" draws the first grasp again, thick and yellow: the first candidate
                  grasp_trial sends to execute_grasp; no topic announces which one was executed)
  /tf, /tf_static tf2_msgs/TFMessage                   -> /tf             foxglove.FrameTransforms

Clouds are read in their header's frame and subsampled evenly (deterministically) to at most
``max_points`` points. The WebSocket server keeps no history, so a client that subscribes to a
channel is sent that channel's latest message at once (the table, the grasps, every transform
seen so far, the last clouds), then the live stream. Bad input never stops the node: an empty or
malformed message is skipped with a warning (at most one per topic every 10 s, with the count).
The server is stopped when the node stops (Ctrl-C / SIGINT).
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, Callable

import foxglove
from foxglove.channels import FrameTransformsChannel, PointCloudChannel, SceneUpdateChannel
from foxglove.websocket import ChannelView, Client, ServerListener
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from gpnet_msgs.msg import GraspArray, TablePlane
from gpnet_ros.core.atomic_io import atomic_write_text
from gpnet_ros.nodes.node_runner import LATCHED, StartupError, run_node
from gpnet_ros.recording.foxglove_scene import (
    OBJECT_CLOUD_RGBA,
    RGBA,
    SCENE_CLOUD_RGBA,
    FrameEdge,
    Stamp,
    frame_transform,
    frame_transforms,
    grasp_scene,
    point_cloud,
    table_scene,
)
from gpnet_ros.ros.grasp_messages import from_grasp_array
from gpnet_ros.ros.names import CAMERA_POINTS, GRASPS_SCORED, OBJECT_POINTS, TABLE_PLANE
from gpnet_ros.ros.parameters import Param, declare_parameters
from gpnet_ros.ros.pointcloud2 import cloud_to_xyz
from gpnet_ros.ros.segmentation_messages import from_table_plane
from gpnet_ros.ros.tf_buffer import TF_QOS, TF_STATIC_LISTENER_QOS

#: Foxglove channel topics.
SCENE_CLOUD, OBJECT_CLOUD, TABLE, GRASPS, TF = "/camera/points", "/object_points", "/table_plane", "/grasps", "/tf"
#: Seconds between two "skipped" warnings of one topic.
WARN_PERIOD_S = 10.0
#: What a bad message may raise while it is converted (CloudFormatError is a ValueError).
BAD_INPUT = (ValueError, TypeError, OverflowError, IndexError)


def _stamp(header: Header) -> Stamp:
    return int(header.stamp.sec), int(header.stamp.nanosec)


def _edge(t: TransformStamped) -> FrameEdge:
    """T_parent_child of a ROS transform as a FrameEdge (quaternion x, y, z, w)."""
    tr, r = t.transform.translation, t.transform.rotation
    return FrameEdge(t.header.frame_id, t.child_frame_id, (tr.x, tr.y, tr.z), (r.x, r.y, r.z, r.w),
                     _stamp(t.header))


class _Throttled:
    """Warnings at most once per ``period`` s per key, each with the count skipped since the last."""

    def __init__(self, warn: Callable[[str], None], period: float = WARN_PERIOD_S) -> None:
        self._warn, self._period = warn, period
        self._last: dict[str, float] = {}
        self._count: dict[str, int] = {}
        self._lock = threading.Lock()

    def __call__(self, key: str, reason: str) -> None:
        now = time.monotonic()
        with self._lock:
            self._count[key] = self._count.get(key, 0) + 1
            if now - self._last.get(key, -self._period) < self._period:
                return
            self._last[key], count = now, self._count.pop(key)
        self._warn(f"viewer: skipped {count} message(s) on {key}: {reason}")


class _Latest:
    """The last message logged on each Foxglove channel, and every transform seen (by child
    frame), re-sent to a client when it subscribes. Thread-safe; never logs under its lock."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_topic: dict[str, tuple[Any, Any]] = {}
        self._frames: dict[str, Any] = {}
        self._tf_channel: Any = None

    def keep(self, topic: str, channel: Any, message: Any) -> None:
        with self._lock:
            self._by_topic[topic] = (channel, message)

    def keep_frames(self, channel: Any, frames: list[tuple[str, Any]]) -> None:
        with self._lock:
            self._tf_channel = channel
            self._frames.update(frames)

    def resend(self, topic: str) -> None:
        with self._lock:
            entry = self._by_topic.get(topic)
            if topic == TF and self._frames:
                entry = (self._tf_channel, frame_transforms(list(self._frames.values())))
        if entry is not None:
            channel, message = entry
            channel.log(message)


class _Listener(ServerListener):
    """foxglove-sdk server callbacks: a new subscription gets its channel's latest message."""

    def __init__(self, latest: _Latest) -> None:
        self._latest = latest

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self._latest.resend(channel.topic)


def _start_server(host: str, port: int, context: foxglove.Context, latest: _Latest) -> foxglove.WebSocketServer:
    try:
        return foxglove.start_server(name="gpnet_ros viewer", host=host, port=port, context=context,
                                     server_listener=_Listener(latest))
    except RuntimeError as exc:   # FoxgloveError: port in use, unknown host
        raise StartupError(f"viewer: cannot serve on {host}:{port}: {exc}") from exc


class Viewer(Node):
    def __init__(self) -> None:
        super().__init__("viewer")
        self._p = v = declare_parameters(self, [
            Param("host", "127.0.0.1", "address the WebSocket server binds (0.0.0.0: every interface)",
                  read_only=True),
            Param("port", 8765, "WebSocket port (0: any free port; the one taken is logged)", (0, 65535),
                  read_only=True),
            Param("max_points", 20000, "points per cloud sent at most (subsampled evenly)", (1, 10_000_000)),
            Param("address_file", "", "write the ws:// address to this file once serving ('' = do not)",
                  read_only=True),
        ])
        self._skipped = _Throttled(self.get_logger().warning)
        self._latest = _Latest()
        self._grasp_count = 0   # grasps drawn last: the next update deletes those it does not replace
        # the channels close when their context is dropped: the node holds it
        self._context = context = foxglove.Context()
        self._server = _start_server(v["host"], int(v["port"]), context, self._latest)
        self._scene_cloud = PointCloudChannel(SCENE_CLOUD, context=context)
        self._object_cloud = PointCloudChannel(OBJECT_CLOUD, context=context)
        self._table = SceneUpdateChannel(TABLE, context=context)
        self._grasps = SceneUpdateChannel(GRASPS, context=context)
        self._tf = FrameTransformsChannel(TF, context=context)
        self._subscribe()
        address = f"ws://{v['host']}:{self._server.port}"
        self.get_logger().info(f"viewer: open {address} in Foxglove (Open connection -> Foxglove WebSocket), "
                               f"then add a 3D panel")
        if v["address_file"]:
            atomic_write_text(Path(v["address_file"]), address + "\n")

    def _subscribe(self) -> None:
        self.create_subscription(PointCloud2, CAMERA_POINTS,
                                 lambda m: self._on_cloud(m, self._scene_cloud, SCENE_CLOUD, SCENE_CLOUD_RGBA),
                                 qos_profile_sensor_data)
        self.create_subscription(PointCloud2, OBJECT_POINTS,
                                 lambda m: self._on_cloud(m, self._object_cloud, OBJECT_CLOUD, OBJECT_CLOUD_RGBA),
                                 qos_profile_sensor_data)
        self.create_subscription(TablePlane, TABLE_PLANE, self._on_table, LATCHED)
        self.create_subscription(GraspArray, GRASPS_SCORED, self._on_grasps, 10)
        self.create_subscription(TFMessage, "/tf", lambda m: self._on_tf(m, "/tf"), TF_QOS)
        self.create_subscription(TFMessage, "/tf_static", lambda m: self._on_tf(m, "/tf_static"),
                                 TF_STATIC_LISTENER_QOS)

    def _forward(self, topic: str, channel: Any, message: Any) -> None:
        """Log ``message`` on ``channel`` and keep it for clients that subscribe later."""
        self._latest.keep(topic, channel, message)
        channel.log(message)

    # -- callbacks (each converts at the boundary, then hands arrays to recording.foxglove_scene) --
    def _on_cloud(self, msg: PointCloud2, channel: PointCloudChannel, topic: str, rgba: RGBA) -> None:
        try:
            xyz = cloud_to_xyz(msg)
            if len(xyz) == 0:
                raise ValueError("no finite points")
            cloud = point_cloud(xyz, msg.header.frame_id, _stamp(msg.header), rgba,
                                int(self._p["max_points"]))
        except BAD_INPUT as exc:
            self._skipped(topic, str(exc))
            return
        self._forward(topic, channel, cloud)

    def _on_table(self, msg: TablePlane) -> None:
        try:
            plane = from_table_plane(msg)
            update = table_scene(*(plane or (None, None)), msg.header.frame_id, _stamp(msg.header))
        except BAD_INPUT as exc:
            self._skipped(TABLE, str(exc))
            return
        self._forward(TABLE, self._table, update)

    def _on_grasps(self, msg: GraspArray) -> None:
        try:
            grasps = from_grasp_array(msg)
            update = grasp_scene(grasps.centres, grasps.rotations, grasps.widths, grasps.scores,
                                 msg.header.frame_id, _stamp(msg.header), self._grasp_count)
        except BAD_INPUT as exc:
            self._skipped(GRASPS, str(exc))
            return
        self._grasp_count = len(grasps)
        self._forward(GRASPS, self._grasps, update)

    def _on_tf(self, msg: TFMessage, ros_topic: str) -> None:
        frames = []
        for t in msg.transforms:   # one bad transform is dropped, the rest of the message kept
            try:
                frames.append((t.child_frame_id.lstrip("/"), frame_transform(_edge(t))))
            except BAD_INPUT as exc:
                self._skipped(ros_topic, str(exc))
        if frames:
            self._latest.keep_frames(self._tf, frames)
            self._tf.log(frame_transforms([f for _, f in frames]))

    def destroy_node(self) -> None:
        self._server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(Viewer, args)


if __name__ == "__main__":
    raise SystemExit(main())
