# Static transforms of the simulated cell (the layout of tf2_msgs/TFMessage, which the PyPI ROS
# wheels lack): sim_robot publishes it latched on /static_transforms. Each entry maps points in
# child_frame_id into header.frame_id (translation in metres, rotation as a unit quaternion
# x, y, z, w). Frames: world (table plane z = 0), base_link (the UR5's DH base), camera_optical_frame.
geometry_msgs/TransformStamped[] transforms
