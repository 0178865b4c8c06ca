"""rosbag2 recording: bags written by gpnet_ros.recording.rosbag_io / the recorder node are read back
with a reader that is not the writer (the ``mcap`` package with ``mcap_ros2``'s decoder, which
decodes with the schema stored in the file, as Foxglove does), and their metadata.yaml has the
fields rosbag2 (format version 9) needs."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from gpnet_ros.recording.rosbag_io import BagError, BagWriter, TopicInfo, bag_contents, qos_profile, read_messages

ROOT = Path(__file__).resolve().parents[1]


def _mcap_messages(bag: Path) -> list[tuple[str, str, object]]:
    """(topic, schema name, decoded message) read with mcap + mcap_ros2."""
    files = list(bag.glob("*.mcap"))
    assert len(files) == 1, files
    with open(files[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        return [(ch.topic, schema.name, decoded) for schema, ch, _m, decoded in reader.iter_decoded_messages()]


def _metadata(bag: Path) -> dict:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [p.name for p in bag.glob("*.mcap")]
    assert info["message_count"] == sum(t["message_count"] for t in info["topics_with_message_count"])
    return {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}


def test_bag_round_trip_without_ros(tmp_path):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    PointField, PointCloud2 = store.types["sensor_msgs/msg/PointField"], store.types["sensor_msgs/msg/PointCloud2"]
    pts = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    fields = [PointField(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    cloud = PointCloud2(header=Header(stamp=Time(sec=12, nanosec=5), frame_id="camera_depth_optical_frame"),
                        height=1, width=50, fields=fields, is_bigendian=False, point_step=12, row_step=600,
                        data=np.frombuffer(pts.tobytes(), np.uint8), is_dense=True)
    bag = tmp_path / "bag"
    with BagWriter(bag, [TopicInfo("/camera/points", "sensor_msgs/msg/PointCloud2",
                                   qos=(qos_profile(False, False),))]) as w:
        for i in range(3):
            w.write("/camera/points", 1_000_000_000 + i, store.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
        with pytest.raises(BagError, match="not added"):
            w.write("/tf", 0, b"")
    meta = _metadata(bag)
    topic = meta["/camera/points"]
    # written straight into the file by BagWriter (no DDS, no QoS): all three are there
    assert topic["message_count"] == 3 and topic["topic_metadata"]["serialization_format"] == "cdr"
    assert topic["topic_metadata"]["type_description_hash"] == store.hash_rihs01("sensor_msgs/msg/PointCloud2")
    assert topic["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    msgs = _mcap_messages(bag)
    assert [(t, s) for t, s, _ in msgs] == [("/camera/points", "sensor_msgs/msg/PointCloud2")] * 3
    back = msgs[0][2]
    assert back.header.frame_id == "camera_depth_optical_frame" and back.header.stamp.sec == 12
    assert np.array_equal(np.frombuffer(bytes(back.data), np.float32).reshape(-1, 3), pts)
    assert bag_contents(bag).topics == {"/camera/points": ("sensor_msgs/msg/PointCloud2", 3)}
    assert [m.stamp_ns for m in read_messages(bag)] == [1_000_000_000, 1_000_000_001, 1_000_000_002]
    assert list(read_messages(bag, ["/nothing"])) == []
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag)
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        bag_contents(tmp_path)


def test_unknown_message_type_is_refused_clearly(tmp_path):
    with pytest.raises(BagError, match="no definition of message type 'nope_msgs/msg/Thing'"):
        BagWriter(tmp_path / "b", [TopicInfo("/x", "nope_msgs/msg/Thing")])


@pytest.mark.ros
def test_recorder_node_records_a_graph(ros_node, ros_domain, tmp_path):
    """The recorder, as a process: a latched /tf_static published before it starts, a best-effort
    cloud and a gpnet_msgs GraspArray; SIGINT closes the bag; every message reads back."""
    from conftest import spin_until
    from geometry_msgs.msg import TransformStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header
    from tf2_msgs.msg import TFMessage

    from gpnet_msgs.msg import Grasp, GraspArray
    from gpnet_ros.nodes.node_runner import LATCHED
    from gpnet_ros.ros.pointcloud2 import xyz_to_cloud

    static = ros_node.create_publisher(TFMessage, "/tf_static", LATCHED)
    static.publish(TFMessage(transforms=[TransformStamped(header=Header(frame_id="world"),
                                                          child_frame_id="base_link")]))
    cloud_pub = ros_node.create_publisher(PointCloud2, "camera/points", qos_profile_sensor_data)
    grasp_pub = ros_node.create_publisher(GraspArray, "grasps/scored", 10)
    bag = tmp_path / "rec"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    log = open(tmp_path / "recorder.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "gpnet_ros.nodes.recorder", "--ros-args", "-p", f"output:={bag}",
                             "-p", "topics:=['/camera/points', '/grasps/scored', '/tf_static', '/joint_states']",
                             "-p", "discovery_period:=0.1", "-p", "status_period:=0.2"], env=env, stdout=log,
                            stderr=subprocess.STDOUT)
    try:
        pts = np.random.default_rng(1).uniform(-0.1, 0.1, size=(200, 3)).astype(np.float32)
        header = Header(frame_id="camera_depth_optical_frame")
        header.stamp.sec = 7
        grasps = GraspArray(header=header, planner="antipodal",
                            grasps=[Grasp(width=0.05, score=0.9), Grasp(width=0.03, score=0.4)])
        # until the recorder has subscribed to both (its discovery runs every 0.1 s)
        assert spin_until(ros_node, lambda: cloud_pub.get_subscription_count() > 0
                          and grasp_pub.get_subscription_count() > 0, 30), (tmp_path / "recorder.log").read_text()
        spin_until(ros_node, lambda: False, 1.0)  # the recorder's side of the match too
        for _ in range(5):
            cloud_pub.publish(xyz_to_cloud(pts, header))
            grasp_pub.publish(grasps)
            spin_until(ros_node, lambda: False, 0.1)
        # stop once the recorder says it has written the reliable five (its status line; a loaded
        # machine can take a while to run their callbacks): wait on what it reports, not a duration
        assert spin_until(ros_node, lambda: "/grasps/scored 5" in (tmp_path / "recorder.log").read_text(), 30), \
            (tmp_path / "recorder.log").read_text()
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(30)
        log.close()
    text = (tmp_path / "recorder.log").read_text()
    assert code == 0, text
    assert "bag closed" in text
    meta = _metadata(bag)
    assert set(meta) == {"/camera/points", "/grasps/scored", "/tf_static"}   # no /joint_states publisher
    # the grasps are reliable: all 5 are in the bag; the cloud is best effort: some (not a count)
    assert 1 <= meta["/camera/points"]["message_count"] <= 5 and meta["/grasps/scored"]["message_count"] == 5
    assert meta["/tf_static"]["message_count"] == 1
    # the publishers' type hashes (from the graph) are what the bag carries
    infos = ros_node.get_publishers_info_by_topic("/grasps/scored")
    assert meta["/grasps/scored"]["topic_metadata"]["type_description_hash"] == str(infos[0].topic_type_hash)
    assert meta["/tf_static"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    decoded = _mcap_messages(bag)
    by_topic: dict[str, list] = {}
    for topic, schema, msg in decoded:
        by_topic.setdefault(topic, []).append((schema, msg))
    schema, g = by_topic["/grasps/scored"][0]
    assert schema == "gpnet_msgs/msg/GraspArray" and g.planner == "antipodal"
    assert [round(x.score, 6) for x in g.grasps] == [0.9, 0.4] and g.header.stamp.sec == 7
    schema, c = by_topic["/camera/points"][-1]
    assert schema == "sensor_msgs/msg/PointCloud2" and c.width * c.height == 200
    assert np.allclose(np.frombuffer(bytes(c.data), np.float32).reshape(-1, 3), pts)
    assert by_topic["/tf_static"][0][1].transforms[0].child_frame_id == "base_link"


@pytest.mark.ros
def test_depth_clouds_cross_processes_without_loss(ros_node, ros_domain, tmp_path):
    """Full-size camera clouds (320 x 240 points, 0.9 MB) published best effort reach another
    process: gpnet_ros's Fast DDS profile (config/fastdds.xml) puts them through shared memory.
    Without it they go over UDP loopback in fragments, and 1 of 20 arrived on the developers'
    machine. The other process is the recorder; its bag counts what arrived."""
    from conftest import spin_until
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header

    from gpnet_ros.launch.processes import NodeProcess, ros_environment
    from gpnet_ros.ros.pointcloud2 import xyz_to_cloud

    pub = ros_node.create_publisher(PointCloud2, "camera/points", qos_profile_sensor_data)
    bag = tmp_path / "clouds"
    rec = NodeProcess("recorder", ["-p", f"output:={bag}", "-p", "topics:=['/camera/points']",
                                   "-p", "discovery_period:=0.1"], env=ros_environment(ros_domain),
                      log_path=tmp_path / "recorder.log").start()
    try:
        assert spin_until(ros_node, lambda: pub.get_subscription_count() > 0, 30), rec.log_text()
        spin_until(ros_node, lambda: False, 1.0)  # the recorder's side of the match too
        pts = np.random.default_rng(2).uniform(0.3, 0.9, size=(320 * 240, 3)).astype(np.float32)
        cloud = xyz_to_cloud(pts, Header(frame_id="camera_depth_optical_frame"))
        assert len(cloud.data) >= 900_000
        for _ in range(10):
            pub.publish(cloud)
            spin_until(ros_node, lambda: False, 0.2)
        spin_until(ros_node, lambda: False, 1.0)
    finally:
        assert rec.stop() == 0, rec.log_text()
    # best effort: not a count of deliveries, but far more than UDP's fragments let through (1 of 20)
    assert bag_contents(bag).topics["/camera/points"][1] >= 3, rec.log_text()
