"""The parallel-jaw gripper (Robotiq 2F-85): its geometry, and the collision checks planners
and the executor run against a cloud, a height map or the table."""
