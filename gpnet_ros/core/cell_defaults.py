"""The simulated cell's protocol constants, one home each (the in-process protocol, the ROS trial
nodes, sim_robot, the executor, the online training views and the benches import them).

- ``SUCCESS_HEIGHT``: the paper's real-robot rule, "lifts the object above 30 cm" (DESIGN.md 3):
  a trial succeeds when the object rose at least this much during the lift.
- ``LIFT_HEIGHT``: the TCP lift the protocol asks the executor for, 2 cm above the success
  height, so that an object which slides a little in the fingers still clears it.
- ``DEPTH_NOISE_STD``: the i.i.d. Gaussian depth noise of the simulated camera, m (the `ideal`
  camera's; 1 mm).
- ``PRE_GRASP_DISTANCE``: the pre-grasp's back-off along -approach, m: the executor comes in
  from there, grasp_server publishes it (``approach_distance``), and the gripper checks clear the
  gripper's sweep over it (``GripperChecks.approach_sweep``).
- ``WORKSPACE_MIN`` / ``WORKSPACE_MAX``: the box over the table (world frame, m) that may hold
  objects: the clutter piles' 0.30 m area plus their 0.10 m margin and the objects' size, below
  the arm's home pose (TCP at 0.45 m) and away from its base (x = -0.6).
"""
from __future__ import annotations

SUCCESS_HEIGHT = 0.30
LIFT_HEIGHT = 0.32
DEPTH_NOISE_STD = 0.001
PRE_GRASP_DISTANCE = 0.10
WORKSPACE_MIN = (-0.35, -0.35, -0.05)
WORKSPACE_MAX = (0.35, 0.35, 0.40)
