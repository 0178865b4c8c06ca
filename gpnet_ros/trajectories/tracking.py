"""Following a commanded joint trajectory as a joint trajectory controller does (ROS-free): the
goal turned into control-period samples with its start checked, the path tolerance watched at
every sample, and the goal tolerance judged at the end. sim_robot's FollowJointTrajectory server
is this plus messages; the error codes it answers with are control_msgs'."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpnet_ros.trajectories.resample import resample
from gpnet_ros.trajectories.ruckig_motion import SampledTrajectory

#: A trajectory whose first point (at t = 0) is farther than this from both the setpoint and the
#: measured joints is refused, rad: it would make the arm jump.
MAX_START_GAP = 0.05


def prepare_trajectory(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray | None, period: float,
                       q_set: np.ndarray, q_now: np.ndarray) -> tuple[SampledTrajectory | None, str]:
    """(the waypoints (times (T,), positions (T, J), velocities (T, J) or None) resampled at the
    control ``period`` from the setpoint ``q_set``, "") or (None, why it is refused). A first point
    after t = 0 is reached from the setpoint; one at t = 0 must lie near the arm."""
    late_start = float(times[0]) > 1e-9
    traj = resample(times, positions, velocities, period, start=q_set)
    gap = float(min(np.abs(traj.positions[0] - q_set).max(), np.abs(traj.positions[0] - q_now).max()))
    if gap > MAX_START_GAP and not late_start:
        return None, (f"trajectory starts {gap:.3f} rad away from both the current setpoint and the measured "
                      f"joints (limit {MAX_START_GAP:g})")
    return traj, ""


@dataclass
class PathMonitor:
    """Watches the measured joints against the trajectory's samples: the first sample at which a
    joint is farther than its path tolerance (rad, inf = unchecked) is kept as ``violation``."""

    positions: np.ndarray            # (T, J) the trajectory's samples
    path_tolerance: np.ndarray       # (J,)
    joint_names: tuple[str, ...]
    violation: str = field(default="", init=False)

    def error(self, k: int, q: np.ndarray) -> np.ndarray:
        """Measured minus desired (J,) at sample ``k`` (clamped to the last); records a violation."""
        k = min(k, len(self.positions) - 1)
        err = np.asarray(q) - self.positions[k]
        if not self.violation and np.any(bad := np.abs(err) > self.path_tolerance):
            j = int(np.argmax(bad))
            self.violation = (f"{self.joint_names[j]} is {abs(err[j]):.4f} rad from the trajectory at point {k} "
                              f"(path tolerance {self.path_tolerance[j]:g})")
        return err


def goal_tolerance_problem(final_error: np.ndarray, goal_tolerance: np.ndarray, joint_names: tuple[str, ...],
                           goal_time: float) -> str:
    """Why the arm did not reach the goal (a joint's final error beyond its tolerance after
    ``goal_time`` s), or ""."""
    bad = np.abs(final_error) > goal_tolerance
    if not np.any(bad):
        return ""
    j = int(np.argmax(bad))
    return (f"{joint_names[j]} ends {abs(final_error[j]):.4f} rad from the goal "
            f"(goal tolerance {goal_tolerance[j]:g}, after {goal_time:g} s)")
