# Default parameters of grasp_server (ROS 2 params-file form):
#   ros2 run gpnet_ros grasp_server --ros-args --params-file config/grasp_server.yaml
grasp_server:
  ros__parameters:
    planner: gpnet         # gpnet (shipped model), gpnet_naive, antipodal, random
    max_grasps: 20         # publish at most this many grasps, best first
    table_height: 0.0      # table surface z in the cloud's frame, metres
    seed: 0                # seed of sampling planners
