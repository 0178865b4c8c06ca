# Gripper target: position (gap, m, by the documented convention) and maximum effort (N).
float64 position
float64 max_effort
