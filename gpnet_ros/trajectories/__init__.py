"""Time-optimal, jerk-limited joint trajectories with Ruckig (ROS-free)."""
