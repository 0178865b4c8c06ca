"""gpnet_ros: GPNet 6-DOF grasp planning for ROS 2 Jazzy.

The sub-packages ``core``, ``objects``, ``sim``, ``data``, ``planning`` are ROS-free;
``ros`` (message conversions) and ``nodes`` (executables) are the only ones importing rclpy.
"""
__version__ = "0.1.0"
