"""Physics grasp trials in PyBullet (the paper's appendix "Dataset Acquisition Framework").

One code path labels sampled grasps for the dataset and scores predicted grasps in the evaluation
harness: :func:`run_trials`.

Frames and units
----------------
Grasps are given in the OBJECT frame of a :class:`~gpnet_ros.sim.world.StablePose` (origin on the
table under the centre of mass, axes parallel to WORLD) as a
:class:`~gpnet_ros.core.grasp_frame.GraspPoses` batch: centres (N,3) m, rotations (N,3,3) with
columns ``[x, y, z]`` = ``[closing, y, approach]``, widths (N,) m. The gripper's root frame is the
grasp (TCP) frame, so the gripper is placed at ``T_world_grasp = T_world_object @ T_object_grasp``.
Optional contacts ``c1`` / ``c2`` (N,3) are in the OBJECT frame too. A grasp turned 180 deg about
its z is the same grasp: the pad-to-contact matching takes the better of both assignments.

Procedure per grasp
-------------------
1. Restore the saved world (object resting in its stable pose) without the contacts the trial
   before left (:meth:`TrialWorld.restore_fresh`): every trial starts from the same bodies,
   joints and an empty contact cache, so its label does not depend on the trials run before it
   (:data:`TRIAL_RESET`; docs/DESIGN_NOTES.md).
2. Place the OPEN gripper at the grasp pose, opening ``min(width + open_margin, max_width)`` (or
   ``config.open_width``). Widths above ``GripperSpec.max_width`` open to ``max_width``; with
   the width check on they end UNTOUCHED.
3. COLLISION if ``getClosestPoints`` finds the gripper penetrating the table or the object deeper
   than ``penetration_tolerance`` (geometry only, no physics).
4. Close both fingers (velocity control at ``GripperSpec.close_speed``, force limited) until both
   pads touch the object. Judged at that moment, each pad's stop corrected by its contact depth:
   UNTOUCHED if a pad does not touch, if the closed width differs from ``width`` by more than
   ``width_tolerance``, or (contacts given) if a pad stopped farther than ``contact_tolerance``
   along the closing axis from where its planned contact lies (this catches pads that hit
   another part of the object first and objects pushed aside).
5. Squeeze with the finger force (torque control), ramped up over ``squeeze_duration`` and then
   held through the rest of the trial; lift ``lift_height`` (smooth profile), shake along world
   x then y, hold. SUCCESS if both pads still touch the object and it has risen at least
   ``success_height_fraction * lift_height``; otherwise FAILURE.

The gripper floats: a JOINT_FIXED constraint to the world (moved with ``changeConstraint``, force
limited) holds it against gravity and moves it.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Optional, Tuple

import numpy as np
import pybullet as p

from gpnet_ros.core.grasp_frame import GraspPoses
from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.gripper.spec import STROKE, GripperSpec
from gpnet_ros.sim.world import StablePose, TrialWorld, pos_quat

log = logging.getLogger(__name__)

#: How a trial starts. 1: ``p.restoreState`` alone (labels and figures before 2026-12-25: the
#: contact cache of the trial before survived); 2: :meth:`TrialWorld.restore_fresh`.
#: ``gpnet eval`` records it and ``gpnet compare`` refuses to pair runs that differ in it.
TRIAL_RESET = 2


@dataclass(frozen=True)
class TrialConfig:
    """Settings of the physics trial.

    The defaults (240 Hz, 20 solver iterations, contact checks every 4th step
    of the lift) were chosen against :meth:`high_fidelity` (240 Hz, 50
    iterations): they give nearly the same labels, where coarser steps drop
    low-friction grasps. The step count, not the iteration count, dominates
    the cost (docs/DESIGN_NOTES.md).

    Attributes:
        timestep: physics step, s.
        solver_iterations: Bullet constraint solver iterations.
        penetration_tolerance: initial penetration above which a grasp is a
            COLLISION, m (paper: 2 mm).
        contact_tolerance: largest distance, along the closing axis, between
            where a pad stopped and its planned contact, m; ``None`` disables
            the check (it is also skipped when no contacts are given).
        width_tolerance: largest ``|closed width - width|``, m; ``None``
            disables the check (e.g. for predicted grasps).
        open_margin: extra opening beyond the grasp width before closing, m
            (total over both fingers).
        open_width: if set, always open to this width, m (clipped to the stroke).
        close_timeout: longest closing phase, s.
        squeeze_duration: after both pads touch, the finger force ramps from
            0 to ``GripperSpec.finger_force`` over this time, s, before the lift.
        lift_height: m; lift_duration: s (smooth cosine profile).
        shake_amplitude: m; shake_duration: s (one cycle along world x, then
            one along world y, profile ``A sin^3(2 pi t / T)`` with
            ``T = shake_duration / 2``; peak acceleration about
            ``3 A (2 pi / T)^2``: 16 m/s^2 with the defaults). The lift's peak
            acceleration is ``lift_height (pi / lift_duration)^2 / 2`` (5.5 m/s^2).
        hold_duration: s, at the top before the final check.
        check_every: steps between contact checks during lift/shake (an object
            that left both pads ends the trial early as FAILURE).
        constraint_force: force limit of the constraint that carries the
            gripper, N.
        success_height_fraction: the object's centre of mass must have risen by
            at least this fraction of ``lift_height``.
    """

    timestep: float = 1.0 / 240.0
    solver_iterations: int = 20
    penetration_tolerance: float = 0.002
    contact_tolerance: Optional[float] = 0.01
    width_tolerance: Optional[float] = 0.01
    open_margin: float = 0.02
    open_width: Optional[float] = None
    close_timeout: float = 0.5
    squeeze_duration: float = 0.05
    lift_height: float = 0.1
    lift_duration: float = 0.3
    shake_amplitude: float = 0.003
    shake_duration: float = 0.3
    hold_duration: float = 0.1
    check_every: int = 4
    constraint_force: float = 500.0
    success_height_fraction: float = 0.5

    @staticmethod
    def high_fidelity() -> "TrialConfig":
        """Slow reference: 240 Hz, 50 solver iterations, contact checks every step."""
        return replace(TrialConfig(), timestep=1.0 / 240.0, solver_iterations=50, check_every=1)

    @staticmethod
    def for_predictions(open_width: float = STROKE) -> "TrialConfig":
        """Settings for scoring predicted grasps (evaluation harness): open to
        ``open_width`` and skip the width / contact checks, which only make
        sense for grasps sampled from known contacts."""
        return replace(TrialConfig(), open_width=open_width, width_tolerance=None,
                       contact_tolerance=None)

    def steps(self, duration: float) -> int:
        """Number of physics steps covering ``duration`` seconds (at least 1)."""
        return max(1, int(round(duration / self.timestep)))


@dataclass(frozen=True)
class TrialResults:
    """Outcome of :func:`run_trials` for N grasps.

    Attributes:
        labels: (N,) uint8 :class:`TrialLabel` values.
        closed_widths: (N,) jaw opening after closing, m (NaN for COLLISION).
        contacts: (N, 2, 3) mean contact point of the -x pad and the +x pad on
            the object, OBJECT frame, m (NaN where a pad had no contact).
        steps: (N,) physics steps each trial took.
        elapsed_s: wall time of the whole call, s.
    """

    labels: np.ndarray
    closed_widths: np.ndarray
    contacts: np.ndarray
    steps: np.ndarray
    elapsed_s: float

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def trials_per_s(self) -> float:
        return len(self.labels) / self.elapsed_s if self.elapsed_s > 0 else float("inf")

    def counts(self) -> dict:
        """Number of trials per label name."""
        return {lab.name: int(np.sum(self.labels == lab)) for lab in TrialLabel}


#: A contact point counts as touching at a distance up to this, m. PyBullet
#: also reports speculative points with a positive gap; those must not count,
#: or the squeeze starts before the pads bear on the object.
TOUCH_DISTANCE = 1e-4


def _pad_contact(cid: int, gripper: int, obj: int, link: int) -> Tuple[Optional[np.ndarray], float]:
    """Mean contact point on the object (WORLD) and the smallest contact
    distance (m, negative = penetration) of one finger; ``(None, 0.0)`` if none."""
    pts = [c for c in p.getContactPoints(gripper, obj, link, -1, physicsClientId=cid)
           if c[8] <= TOUCH_DISTANCE]
    if not pts:
        return None, 0.0
    return np.mean([c[6] for c in pts], axis=0), min(c[8] for c in pts)


def _touching(cid: int, gripper: int, obj: int, link: int) -> bool:
    pts = p.getContactPoints(gripper, obj, link, -1, physicsClientId=cid)
    return any(c[8] <= TOUCH_DISTANCE for c in pts)


def _penetrates(cid: int, a: int, b: int, tol: float) -> bool:
    pts = p.getClosestPoints(a, b, 0.0, physicsClientId=cid)
    return any(c[8] < -tol for c in pts)


def _smooth_shake(u: float) -> float:
    """Displacement profile on u in [0, 1]: one sine cycle with zero end velocities."""
    return math.sin(2.0 * math.pi * u) ** 3


@dataclass(frozen=True)
class _Setup:
    """Per-call constants of :func:`run_trials`."""

    cid: int
    gripper: int
    obj: int
    plane: int
    constraint: int
    links: Tuple[int, int]
    spec: GripperSpec
    config: TrialConfig
    com_z0: float
    T_ow: np.ndarray


def _place_open(s: _Setup, T_wg: np.ndarray, width: float) -> bool:
    """Put the open gripper at ``T_wg`` (world) and hold it there; True when it then
    penetrates the table or the object deeper than ``penetration_tolerance``."""
    cid, gid, cfg = s.cid, s.gripper, s.config
    pos, quat = pos_quat(T_wg)
    open_w = cfg.open_width if cfg.open_width is not None else width + cfg.open_margin
    q_open = min(open_w, s.spec.max_width) / 2
    p.resetBasePositionAndOrientation(gid, pos, quat, physicsClientId=cid)
    for link in s.links:
        p.resetJointState(gid, link, q_open, 0.0, physicsClientId=cid)
    p.changeConstraint(s.constraint, pos, quat, maxForce=cfg.constraint_force,
                       physicsClientId=cid)
    tol = cfg.penetration_tolerance
    return _penetrates(cid, gid, s.plane, tol) or _penetrates(cid, gid, s.obj, tol)


def _one_trial(s: _Setup, T_wg: np.ndarray, width: float,
               contacts_w: Optional[Tuple[np.ndarray, np.ndarray]]):
    """Run one trial from the restored state. Returns (label, closed width,
    (2,3) mean pad contacts in OBJECT frame, steps)."""
    cid, gid, oid, links, cfg, spec = s.cid, s.gripper, s.obj, s.links, s.config, s.spec
    found = np.full((2, 3), np.nan)
    pos, quat = pos_quat(T_wg)
    # 3. Geometric collision check, no physics.
    if _place_open(s, T_wg, width):
        return TrialLabel.COLLISION, np.nan, found, 0

    # 4. Close until both pads touch (or the fingers pass the planned width).
    v = -spec.close_speed
    p.setJointMotorControlArray(gid, links, p.VELOCITY_CONTROL, targetVelocities=[v, v],
                                forces=[spec.finger_force] * 2, physicsClientId=cid)
    w_floor = 1e-3
    if cfg.width_tolerance is not None:
        w_floor = max(w_floor, width - cfg.width_tolerance - 1e-3)
    both = False
    step = 0
    n_close = cfg.steps(cfg.close_timeout)
    while step < n_close:
        p.stepSimulation(physicsClientId=cid)
        step += 1
        if _touching(cid, gid, oid, links[0]) and _touching(cid, gid, oid, links[1]):
            both = True
            break
        qs = p.getJointStates(gid, links, physicsClientId=cid)
        if qs[0][0] + qs[1][0] < w_floor:
            break
    qs = p.getJointStates(gid, links, physicsClientId=cid)
    m0, d0 = _pad_contact(cid, gid, oid, links[0])
    m1, d1 = _pad_contact(cid, gid, oid, links[1])
    q0, q1 = qs[0][0] - d0, qs[1][0] - d1  # pad stops corrected by contact depth
    closed = q0 + q1
    for k, m in enumerate((m0, m1)):
        if m is not None:
            found[k] = s.T_ow[:3, :3] @ m + s.T_ow[:3, 3]
    if not both or m0 is None or m1 is None:
        return TrialLabel.UNTOUCHED, closed, found, step
    if cfg.width_tolerance is not None and abs(closed - width) > cfg.width_tolerance:
        return TrialLabel.UNTOUCHED, closed, found, step
    if contacts_w is not None and cfg.contact_tolerance is not None:
        # Planned contacts along the closing axis (grasp frame) against where
        # each pad's inner face stopped: -q0 (left) and +q1 (right).
        R_gw = T_wg[:3, :3].T
        x1, x2 = (float((R_gw @ (c - T_wg[:3, 3]))[0]) for c in contacts_w)
        err = max(abs(min(x1, x2) + q0), abs(max(x1, x2) - q1))
        if err > cfg.contact_tolerance:
            return TrialLabel.UNTOUCHED, closed, found, step

    # 5. Squeeze with a constant force. TORQUE_CONTROL is exact, whereas a
    # velocity motor reaches its force limit only with many solver iterations.
    # PyBullet clears joint torques after every step: they are set every step.
    # The force ramps up linearly over the squeeze, so the pads do not hit.
    squeeze = [-spec.finger_force] * 2
    p.setJointMotorControlArray(gid, links, p.VELOCITY_CONTROL, targetVelocities=[0.0, 0.0],
                                forces=[0.0, 0.0], physicsClientId=cid)
    n_squeeze = cfg.steps(cfg.squeeze_duration)
    for k in range(1, n_squeeze + 1):
        f = -spec.finger_force * k / n_squeeze
        p.setJointMotorControlArray(gid, links, p.TORQUE_CONTROL, forces=[f, f],
                                    physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
        step += 1

    # Lift, shake (one smooth cycle along world x, then one along y), hold.
    base = np.asarray(pos)
    n_lift, n_shake = cfg.steps(cfg.lift_duration), cfg.steps(cfg.shake_duration)
    half = max(1, n_shake // 2)
    for k in range(1, n_lift + n_shake + cfg.steps(cfg.hold_duration) + 1):
        target = base.copy()
        if k <= n_lift:
            target[2] += cfg.lift_height * 0.5 * (1.0 - math.cos(math.pi * k / n_lift))
        else:
            target[2] += cfg.lift_height
            ks = k - n_lift
            if ks <= half:
                target[0] += cfg.shake_amplitude * _smooth_shake(ks / half)
            elif ks <= n_shake:
                target[1] += cfg.shake_amplitude * _smooth_shake((ks - half) / (n_shake - half))
        p.changeConstraint(s.constraint, target.tolist(), quat, maxForce=cfg.constraint_force,
                           physicsClientId=cid)
        p.setJointMotorControlArray(gid, links, p.TORQUE_CONTROL, forces=squeeze,
                                    physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
        step += 1
        if k % cfg.check_every == 0 and not (
                _touching(cid, gid, oid, links[0]) or _touching(cid, gid, oid, links[1])):
            return TrialLabel.FAILURE, closed, found, step  # dropped: stop early
    com_z = p.getBasePositionAndOrientation(oid, physicsClientId=cid)[0][2]
    held = _touching(cid, gid, oid, links[0]) and _touching(cid, gid, oid, links[1])
    if held and com_z - s.com_z0 >= cfg.success_height_fraction * cfg.lift_height:
        return TrialLabel.SUCCESS, closed, found, step
    return TrialLabel.FAILURE, closed, found, step


def _setup(world: TrialWorld, stable_pose: StablePose, config: TrialConfig) -> tuple[_Setup, int]:
    """Restore the object in ``stable_pose``, save that state; (per-call constants, state id)."""
    obj = world.require_object(stable_pose.model_name)
    T_wo = np.asarray(stable_pose.T_world_object, dtype=float)
    cid = world.client
    world.restore_fresh(obj.clean_state)
    world.set_physics(config.timestep, config.solver_iterations)
    world.set_object_pose(stable_pose.T_world_model)
    state = p.saveState(physicsClientId=cid)
    setup = _Setup(cid, world.gripper_id, obj.body, world.plane_id, world.gripper_constraint,
                   world.finger_links, world.gripper, config,
                   float(stable_pose.T_world_model[2, 3]), np.linalg.inv(T_wo))
    return setup, state


def choose_depths(world: TrialWorld, stable_pose: StablePose, grasps: GraspPoses,
                  shifts: np.ndarray, config: TrialConfig = TrialConfig(),
                  limit: Optional[int] = None) -> np.ndarray:
    """The grasp depth of each grasp: the first of ``shifts`` (m, ascending, e.g. 0, 4, 8,
    12 mm) by which the open gripper, backed away from the object along its approach axis
    (centre moved by ``-shift * z``), does not penetrate the table or the object.

    A geometric test only (no physics), the same one a trial starts with; NaN where every
    shift collides, and for the grasps after the ``limit``-th collision-free one (when
    given: the caller needs no more). Grasps (OBJECT frame) as for :func:`run_trials`.
    Returns (N,) metres.
    """
    shifts = np.asarray(shifts, dtype=float).reshape(-1)
    n = len(grasps)
    out = np.full(n, np.nan)
    if n == 0:
        return out
    s, state = _setup(world, stable_pose, config)
    T_wo = np.asarray(stable_pose.T_world_object, dtype=float)
    T_wg_all = np.einsum("ij,njk->nik", T_wo, grasps.matrices())
    found = 0
    try:
        for i in range(n):
            if limit is not None and found >= limit:
                break
            for d in shifts:
                T = T_wg_all[i].copy()
                T[:3, 3] -= d * T[:3, 2]
                if not _place_open(s, T, float(grasps.widths[i])):
                    out[i] = d
                    found += 1
                    break
    finally:
        world.restore_fresh(state)
        p.removeState(state, physicsClientId=s.cid)
        world.park_gripper()
    return out


def run_trials(world: TrialWorld, stable_pose: StablePose, grasps: GraspPoses,
               config: TrialConfig = TrialConfig(),
               contacts: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> TrialResults:
    """Run one physics trial per grasp on the object resting in ``stable_pose``.

    Args:
        world: a world with the object of ``stable_pose.model_name`` loaded
            (e.g. by :meth:`TrialWorld.settle` or :meth:`TrialWorld.load_object`).
        stable_pose: the resting pose; grasps are in its OBJECT frame.
        grasps: N grasps (OBJECT frame).
        config: trial settings (:meth:`TrialConfig.for_predictions` for
            predicted grasps).
        contacts: optional ``(c1, c2)``, each (N,3), OBJECT frame: the planned
            contacts of the two pads (either assignment is accepted).

    Returns:
        :class:`TrialResults`. The world is left with the gripper parked.
    """
    t0 = time.perf_counter()
    n = len(grasps)
    T_wo = np.asarray(stable_pose.T_world_object, dtype=float)
    cw = None
    if contacts is not None:
        cw = [np.asarray(c, dtype=float).reshape(n, 3) @ T_wo[:3, :3].T + T_wo[:3, 3]
              for c in contacts]
    T_wg_all = np.einsum("ij,njk->nik", T_wo, grasps.matrices())
    labels = np.empty(n, dtype=np.uint8)
    closed = np.full(n, np.nan)
    found = np.full((n, 2, 3), np.nan)
    steps = np.zeros(n, dtype=np.int64)

    setup, state = _setup(world, stable_pose, config)
    cid = setup.cid
    try:
        for i in range(n):
            world.restore_fresh(state)
            c_i = None if cw is None else (cw[0][i], cw[1][i])
            labels[i], closed[i], found[i], steps[i] = _one_trial(
                setup, T_wg_all[i], float(grasps.widths[i]), c_i)
    finally:
        world.restore_fresh(state)
        p.removeState(state, physicsClientId=cid)
        world.park_gripper()

    elapsed = time.perf_counter() - t0
    res = TrialResults(labels, closed, found, steps, elapsed)
    log.debug("%d trials in %.3f s (%.1f/s): %s", n, elapsed, res.trials_per_s, res.counts())
    return res
