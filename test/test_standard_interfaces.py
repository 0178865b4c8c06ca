"""The tf2_msgs / control_msgs types gpnet_ros uses carry Jazzy's type hashes, so they
interoperate with a real ur_robot_driver, a Robotiq driver, RViz or Foxglove. In the venv they
come from venv_interfaces/ (built by `make setup`); under a system ROS from its packages: the
hashes must match either way. Expected hashes: Jazzy's generated code (rosidl RIHS01)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

JAZZY_HASHES = {
    "tf2_msgs/msg/TFMessage": "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "control_msgs/msg/JointTolerance": "c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "control_msgs/msg/JointComponentTolerance": "739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4",
    "control_msgs/msg/GripperCommand": "57eb8f326c9889ca8bb34ead82cc94cc09bf6bc5c3b6c09546dca3a00b589890",
    "control_msgs/action/FollowJointTrajectory": "738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "control_msgs/action/FollowJointTrajectory_Goal":
        "8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205",
    "control_msgs/action/FollowJointTrajectory_Result":
        "8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220",
    "control_msgs/action/FollowJointTrajectory_Feedback":
        "3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49",
    "control_msgs/action/GripperCommand": "e17c0e644eccf14bea84a0a93e0977182872c2eb7873ca6694900059b46dbc84",
}


def _installed_hashes(interface: str) -> dict[str, str]:
    from ament_index_python.packages import get_package_share_directory

    package, kind, name = interface.split("/")
    description = Path(get_package_share_directory(package)) / kind / f"{name.split('_')[0]}.json"
    hashes = json.loads(description.read_text())["type_hashes"]
    return {h["type_name"]: h["hash_string"].removeprefix("RIHS01_") for h in hashes}


@pytest.mark.parametrize("interface", sorted(JAZZY_HASHES))
def test_type_hash_is_jazzys(interface):
    assert _installed_hashes(interface)[interface] == JAZZY_HASHES[interface]


def test_constants_and_fields_as_control_msgs_defines_them():
    from control_msgs.action import FollowJointTrajectory, GripperCommand
    from control_msgs.msg import JointComponentTolerance
    from tf2_msgs.msg import TFMessage

    r = FollowJointTrajectory.Result
    assert (r.SUCCESSFUL, r.INVALID_GOAL, r.INVALID_JOINTS, r.OLD_HEADER_TIMESTAMP, r.PATH_TOLERANCE_VIOLATED,
            r.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)
    assert JointComponentTolerance.ROTATION == 5
    assert list(GripperCommand.Result.get_fields_and_field_types()) == ["position", "effort", "stalled",
                                                                         "reached_goal"]
    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}
