"""Robot kinematics (ROS-free): the UR5 (CB3) from its DH parameters, analytic IK, branch choice."""
