"""PyBullet simulation: the trial world and physics trials, rendered views, the UR5 cell.

See :mod:`gpnet_ros.sim.world`, :mod:`gpnet_ros.sim.trial`, :mod:`gpnet_ros.sim.views` and
:mod:`gpnet_ros.sim.robot_world`; the gripper itself is :mod:`gpnet_ros.gripper.spec`.
"""
