"""System-ROS launch file for the closed loop (ros2 launch gpnet_ros closed_loop.launch.py).

The pip set-up has no `ros2 launch`; `make demo` / `gpnet demo` use the project's own launcher
(gpnet_ros/launch/closed_loop_demo.py) and run the protocol for several planners. This file
starts the same graph once: sim_robot, segmentation_node, grasp_server, ur5_executor and
grasp_trial (which exits when the protocol is done).
"""
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription


def generate_launch_description():
    planner = LaunchConfiguration("planner")
    trials = LaunchConfiguration("trials")
    gui = LaunchConfiguration("gui")
    return LaunchDescription([
        DeclareLaunchArgument("planner", default_value="gpnet"),
        DeclareLaunchArgument("trials", default_value="3"),
        DeclareLaunchArgument("gui", default_value="false"),
        Node(package="gpnet_ros", executable="sim_robot",
             parameters=[{"camera_period": 0.0, "gui": ParameterValue(gui, value_type=bool)}]),
        Node(package="gpnet_ros", executable="segmentation_node"),
        Node(package="gpnet_ros", executable="grasp_server", parameters=[{"planner": planner}]),
        Node(package="gpnet_ros", executable="ur5_executor", parameters=[{"use_sim_time": True}]),
        Node(package="gpnet_ros", executable="grasp_trial", output="screen",
             parameters=[{"use_sim_time": True, "trials": ParameterValue(trials, value_type=int), "planner": planner}]),
    ])
