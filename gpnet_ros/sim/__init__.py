"""PyBullet simulation: free-floating parallel-jaw gripper, trial world, physics trials.

See :mod:`gpnet_ros.sim.gripper`, :mod:`gpnet_ros.sim.world` and
:mod:`gpnet_ros.sim.trial`.
"""

from gpnet_ros.sim.gripper import GripperSpec
from gpnet_ros.sim.trial import TrialConfig, TrialLabel, TrialResults, run_trials
from gpnet_ros.sim.world import SettleConfig, StablePose, TrialWorld

__all__ = [
    "GripperSpec",
    "SettleConfig",
    "StablePose",
    "TrialConfig",
    "TrialLabel",
    "TrialResults",
    "TrialWorld",
    "run_trials",
]
