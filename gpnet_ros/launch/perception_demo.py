"""Perception demo over real ROS 2 processes: start grasp_server, publish one object cloud on
/object_points, print the grasps that come back on /grasps/scored, stop the server.

This is the largest piece of the pipeline that exists so far; the closed-loop demo (sim_robot,
segmentation, executor, protocol) replaces it as it lands.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gpnet_msgs.msg import GraspArray
from gpnet_ros.launch.processes import NodeProcess, ros_environment, wait_for
from gpnet_ros.nodes.echo_grasps import format_grasp_array
from gpnet_ros.ros.pointcloud2 import xyz_to_cloud


def box_cloud(size=(0.06, 0.05, 0.10), num_points=2048, seed=0) -> np.ndarray:
    """Points (N, 3) on the top and side faces of a box standing on the table (world frame,
    table z = 0), as a camera above and to the side would see them: the +x, +y and top faces."""
    rng = np.random.default_rng(seed)
    sx, sy, sz = size
    faces = rng.integers(0, 3, num_points)
    u, v = rng.uniform(-0.5, 0.5, num_points), rng.uniform(0.0, 1.0, num_points)
    pts = np.empty((num_points, 3))
    top, px, py = faces == 0, faces == 1, faces == 2
    pts[top] = np.c_[u[top] * sx, (v[top] - 0.5) * sy, np.full(top.sum(), sz)]
    pts[px] = np.c_[np.full(px.sum(), sx / 2), u[px] * sy, v[px] * sz]
    pts[py] = np.c_[u[py] * sx, np.full(py.sum(), sy / 2), v[py] * sz]
    return pts + np.array([0.5, 0.0, 0.0])


def run_perception_demo(planner: str = "gpnet", domain_id: int | None = None, timeout: float = 30.0,
                        log_dir: Path | None = None) -> int:
    domain_id = domain_id if domain_id is not None else 40 + os.getpid() % 50
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="gpnet_demo_"))
    env = ros_environment(domain_id)
    server = NodeProcess("grasp_server", ["-p", f"planner:={planner}"], env=env,
                         log_path=log_dir / "grasp_server.log").start()
    rclpy.init(domain_id=domain_id)
    node = rclpy.create_node("gpnet_demo")
    received: list[GraspArray] = []
    node.create_subscription(GraspArray, "grasps/scored", received.append, 10)
    pub = node.create_publisher(PointCloud2, "object_points", qos_profile_sensor_data)
    try:
        print(f"[demo] grasp_server started (planner '{planner}', ROS_DOMAIN_ID={domain_id}, log {log_dir})")
        cloud = box_cloud()
        header = Header(frame_id="world")
        t_end = time.monotonic() + timeout
        while not received and time.monotonic() < t_end and server.alive():
            header.stamp = node.get_clock().now().to_msg()
            pub.publish(xyz_to_cloud(cloud, header))
            wait_for(lambda: (rclpy.spin_once(node, timeout_sec=0.05), bool(received))[1], 1.0)
        if not received:
            print("[demo] no grasps received; grasp_server log:\n" + server.log_text())
            return 1
        print("[demo] grasps for a 60 x 50 x 100 mm box at (0.5, 0, 0) in 'world':")
        print(format_grasp_array(received[0]))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        code = server.stop()
        print(f"[demo] grasp_server stopped with exit code {code}")
