# Default parameters of grasp_server (ROS 2 params-file form):
#   ros2 run gpnet_ros grasp_server --ros-args --params-file config/grasp_server.yaml
grasp_server:
  ros__parameters:
    planner: gpnet         # gpnet (shipped model), gpnet_naive, gpnet_table_only, antipodal, random; settable at run time
    model_path: ""         # GPNet checkpoint ("" = the installed shipped model)
    device: cpu            # cpu | cuda | auto
    max_grasps: 20         # publish at most this many grasps, best first
    table_height: 0.0      # table surface z in a z-up cloud frame, m (when no /table_plane in that frame)
    use_table_plane: true  # object frame from /table_plane (segmentation_node) when in the cloud's frame
    seed: 0                # seed of sampling planners
    stats_period: 1.0      # seconds between ~/stats messages
