"""segmentation_node's /objects: every object of a scene with several, over real DDS."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import spin_until
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gpnet_msgs.msg import SegmentedObjectArray
from gpnet_ros.launch.processes import NodeProcess, ros_environment
from gpnet_ros.ros.pointcloud2 import cloud_to_xyz, xyz_to_cloud

pytestmark = pytest.mark.ros


def _scene() -> np.ndarray:
    """An organised 100 x 300 cloud (z up, metres): a table, three boxes, a row of NaN."""
    rng = np.random.default_rng(5)
    table = np.c_[rng.uniform(-0.4, 0.4, (20000, 2)), np.zeros(20000)]

    def box(centre, size, n):
        p = rng.uniform(-0.5, 0.5, (n, 3)) * size
        face = rng.integers(0, 3, n)
        p[np.arange(n), face] = np.sign(rng.uniform(-1, 1, n)) * np.asarray(size)[face] / 2
        return p + np.asarray(centre) + [0, 0, size[2] / 2]

    pts = np.concatenate([table, box((0.2, 0.0, 0.0), (0.04, 0.04, 0.05), 1500),
                          box((-0.2, 0.1, 0.0), (0.06, 0.06, 0.10), 4000),
                          box((0.0, -0.2, 0.0), (0.03, 0.03, 0.15), 2500)])
    pts = np.concatenate([pts, np.full((30000 - len(pts), 3), np.nan)])   # invalid pixels
    return pts


def test_every_object_is_published_and_the_target_follows_the_rule(ros_node, ros_domain, tmp_path):
    node = NodeProcess("segmentation_node", [], env=ros_environment(ros_domain),
                       log_path=tmp_path / "segmentation_node.log").start()
    try:
        arrays: list[SegmentedObjectArray] = []
        targets: list[PointCloud2] = []
        ros_node.create_subscription(SegmentedObjectArray, "objects", arrays.append, 10)
        ros_node.create_subscription(PointCloud2, "object_points", targets.append, 10)
        pub = ros_node.create_publisher(PointCloud2, "camera/points", qos_profile_sensor_data)
        header = Header(frame_id="world")
        header.stamp.sec = 3
        pts = _scene()
        cloud = xyz_to_cloud(pts, header, organised_shape=(100, 300))
        assert spin_until(ros_node, lambda: (pub.publish(cloud), bool(arrays) and bool(targets))[1], 60), \
            node.log_text()
        msg = arrays[0]
        assert msg.header.frame_id == "world" and msg.header.stamp.sec == 3
        assert [o.id for o in msg.objects] == [0, 1, 2] and msg.target_id == 0 and msg.target_rule == "largest"
        back = cloud_to_xyz(cloud, drop_nan=False)
        for o in msg.objects:
            p = back[np.asarray(o.indices)]
            assert o.num_points == len(o.indices) > 100 and np.all(np.isfinite(p))
            assert np.all(p >= [o.bbox_min.x, o.bbox_min.y, o.bbox_min.z])
            assert np.all(p <= [o.bbox_max.x, o.bbox_max.y, o.bbox_max.z])
            assert np.allclose(p.mean(axis=0), [o.centroid.x, o.centroid.y, o.centroid.z])
        largest = msg.objects[0]
        assert abs(largest.base.x + 0.2) < 0.01 and abs(largest.base.y - 0.1) < 0.01
        assert np.allclose(np.sort(cloud_to_xyz(targets[0]), axis=0),
                           np.sort(back[np.asarray(largest.indices)], axis=0))

        # the highest object instead, set at run time
        client = ros_node.create_client(SetParameters, "segmentation_node/set_parameters")
        assert client.wait_for_service(timeout_sec=20)
        future = client.call_async(SetParameters.Request(parameters=[Parameter(
            name="target", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="highest"))]))
        assert spin_until(ros_node, future.done, 20) and future.result().results[0].successful
        n = len(arrays)   # a cloud in flight may still come back with the old rule
        assert spin_until(ros_node, lambda: (pub.publish(cloud),
                                             any(a.target_rule == "highest" for a in arrays[n:]))[1], 30)
        tall = next(a for a in arrays[n:] if a.target_rule == "highest")
        chosen = next(o for o in tall.objects if o.id == tall.target_id)
        assert tall.target_rule == "highest" and abs(chosen.height - 0.15) < 0.01
        assert abs(chosen.base.x) < 0.01 and abs(chosen.base.y + 0.2) < 0.01
    finally:
        assert node.stop() == 0
