"""One PyBullet world for grasp trials: table plane, one object, one gripper.

Frames and units
----------------
* WORLD: table plane ``z = 0``, ``z`` up; metres, radians, kilograms, seconds.
* MODEL frame: the object mesh's own frame (origin at its centre of mass).
* OBJECT frame: origin on the table under the object's centre of mass, axes
  parallel to the world axes: ``T_world_object = translation(com_x, com_y, 0)``.
  Grasps are given in this frame.
* Quaternions are ``(x, y, z, w)`` (PyBullet order).

Each :class:`TrialWorld` owns its own ``p.DIRECT`` client and passes
``physicsClientId`` on every call, so several worlds can coexist in one
process. For throughput, run one world per process.

Friction: Bullet combines two bodies' coefficients by MULTIPLYING them. To make
the effective pad-object and table-object coefficients equal the model's
``friction`` (gamma), the object gets ``gamma`` and the pads and the table get
``1.0`` (see ``pad_friction`` / ``table_friction``).

Collision margins: the object's convex mesh parts get ``collisionMargin = 0``.
Bullet's default 1 mm margin would inflate them, lift resting objects by 1 mm
and read as 1 mm of penetration in every ``getClosestPoints`` check. The
gripper's boxes and the table plane keep their margin inside the geometry, so
all reported distances are the true geometric ones.

PyBullet caches mesh files by path within a process: never rewrite a mesh
file under the same path and reload it in the same process.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import numpy as np
import pybullet as p
import trimesh
from scipy.spatial.transform import Rotation

from gpnet_ros.core.atomic_io import atomic_write_text
from gpnet_ros.gripper.spec import LEFT_FINGER_LINK, RIGHT_FINGER_LINK, GripperSpec

if TYPE_CHECKING:  # pragma: no cover
    from gpnet_ros.objects.model import ObjectModel

log = logging.getLogger(__name__)

#: Where the gripper waits (world frame, m) while it is not in use.
PARKED_POSITION = (0.0, 0.0, 5.0)
#: Where TrialWorld.restore_fresh moves the object, clear of the table and the parked gripper.
OBJECT_APART = (3.0, 3.0, 5.0)


def _pose_to_matrix(pos, quat_xyzw) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quat_xyzw)).reshape(3, 3)
    T[:3, 3] = pos
    return T


def pos_quat(T: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A 4x4 pose as PyBullet's (position, quaternion (x, y, z, w))."""
    quat = Rotation.from_matrix(T[:3, :3]).as_quat()  # (x, y, z, w)
    return tuple(float(v) for v in T[:3, 3]), tuple(float(v) for v in quat)


@dataclass(frozen=True)
class StablePose:
    """A resting configuration of an object on the table.

    Attributes:
        model_name: ``ObjectModel.name`` of the object.
        seed: seed that produced the drop.
        T_world_model: 4x4 pose of the MODEL frame (centre of mass) in WORLD.
        T_world_object: 4x4 pose of the OBJECT frame in WORLD: translation
            ``(com_x, com_y, 0)``, identity rotation.
        settled: True if the velocity thresholds were met before the step limit.
        steps: simulation steps the drop took.
    """

    model_name: str
    seed: int
    T_world_model: np.ndarray
    T_world_object: np.ndarray
    settled: bool = True
    steps: int = 0

    @property
    def T_object_model(self) -> np.ndarray:
        """4x4 pose of the MODEL frame in the OBJECT frame (for sampling grasps)."""
        return np.linalg.inv(self.T_world_object) @ self.T_world_model

    @staticmethod
    def from_model_pose(model_name: str, T_world_model: np.ndarray, seed: int = -1,
                        settled: bool = True, steps: int = 0) -> "StablePose":
        """Build a stable pose from a known model pose (object frame derived from it)."""
        T_world_model = np.asarray(T_world_model, dtype=float).copy()
        T_world_object = np.eye(4)
        T_world_object[:2, 3] = T_world_model[:2, 3]
        return StablePose(model_name, int(seed), T_world_model, T_world_object, settled, steps)


@dataclass
class _LoadedObject:
    name: str
    body: int
    friction: float
    vertices: np.ndarray  # (V, 3) mesh vertices, model frame
    clean_state: int  # saved state with the object parked, gripper parked


@dataclass(frozen=True)
class SettleConfig:
    """Parameters of :meth:`TrialWorld.settle`.

    Attributes:
        drop_height: gap between the table and the object's lowest point at
            release, m.
        timestep: s; solver_iterations: Bullet solver iterations.
        lin_vel_tol: m/s, ang_vel_tol: rad/s: "at rest" thresholds.
        rest_steps: consecutive at-rest steps required.
        max_steps: hard limit on steps.
        rolling_friction: rolling and spinning friction of the object during
            the drop only (m), so that round objects stop rolling; trials use 0.
    """

    drop_height: float = 0.05
    timestep: float = 1.0 / 240.0
    solver_iterations: int = 50
    lin_vel_tol: float = 2e-3
    ang_vel_tol: float = 2e-2
    rest_steps: int = 30
    max_steps: int = 3000
    rolling_friction: float = 1e-3


def compound_urdf(name: str, part_files: list[str], mass: float, cache_dir: Optional[Path] = None) -> Path:
    """A one-link URDF whose collision is the given convex mesh parts (model frame, origin at
    the centre of mass), written once into the cache folder (name keyed by the content)."""
    collisions = "".join(
        f'    <collision><geometry><mesh filename="{f}"/></geometry></collision>\n' for f in part_files)
    text = (f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base">\n'
            f'    <inertial><origin xyz="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>\n'
            f'{collisions}  </link>\n</robot>\n')
    folder = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / f"gpnet_ros_cache_{os.getuid()}"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}_{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
    if not path.is_file():
        atomic_write_text(path, text)
    return path


def create_object_body(cid: int, model: "ObjectModel",
                       cache_dir: Optional[Path] = None) -> tuple[int, np.ndarray]:
    """One dynamic multibody of ``model`` in PyBullet client ``cid``, parked at (1, 1, 2): one
    convex mesh shape per ``model.collision_paths`` entry in the model frame (a compound URDF
    for several), the inertia diagonal from the watertight ``mesh_path`` scaled to ``mass``,
    no collision margin. Returns (body id, the mesh's vertices (V, 3) in the model frame)."""
    parts = [str(Path(f).resolve()) for f in model.collision_paths] or [str(Path(model.mesh_path).resolve())]
    if len(parts) == 1:
        shape = p.createCollisionShape(p.GEOM_MESH, fileName=parts[0], physicsClientId=cid)
        if shape < 0:
            raise RuntimeError(f"PyBullet could not load collision meshes of {model.name}")
        body = p.createMultiBody(baseMass=float(model.mass), baseCollisionShapeIndex=shape,
                                 basePosition=(1.0, 1.0, 2.0), physicsClientId=cid)
    else:
        # createCollisionShapeArray silently keeps only the first 16 shapes
        # (PyBullet's MAX_COMPOUND_COLLISION_SHAPES); a URDF link takes any number.
        urdf = compound_urdf(model.name, parts, float(model.mass), cache_dir)
        body = p.loadURDF(str(urdf), basePosition=(1.0, 1.0, 2.0), physicsClientId=cid)
    mesh = trimesh.load(str(model.mesh_path), force="mesh", process=True)
    inertia_diag = None
    if mesh.is_volume and mesh.volume > 0:
        inertia = np.asarray(mesh.moment_inertia) * (float(model.mass) / mesh.volume)
        inertia_diag = [float(v) for v in np.diag(inertia)]
    # collisionMargin 0: Bullet pads convex meshes by a 1 mm margin by
    # default, which lifts resting objects 1 mm and shows up as 1 mm of
    # false penetration in getClosestPoints (the gripper's and the table's
    # box/plane shapes keep their margin inside the geometry).
    dyn = dict(lateralFriction=float(model.friction), restitution=0.0, collisionMargin=0.0)
    if inertia_diag is not None:
        dyn["localInertiaDiagonal"] = inertia_diag
    else:
        log.warning("mesh of %s is not a volume; using Bullet's inertia", model.name)
    p.changeDynamics(body, -1, physicsClientId=cid, **dyn)
    return body, np.asarray(mesh.vertices, dtype=float)


class TrialWorld:
    """A PyBullet DIRECT world with a table plane, a gripper and one object.

    Args:
        gripper: gripper dimensions and actuation.
        cache_dir: where the generated gripper URDF goes (default: temp folder).
        pad_friction: lateral friction of the finger pads (multiplied with the
            object's, see module docstring).
        table_friction: lateral friction of the table plane.
        gui: open the PyBullet window instead of a DIRECT (headless) client.

    Use as a context manager or call :meth:`close`.
    """

    def __init__(self, gripper: Optional[GripperSpec] = None, cache_dir: Optional[Path] = None,
                 pad_friction: float = 1.0, table_friction: float = 1.0, gui: bool = False) -> None:
        self.gripper = GripperSpec() if gripper is None else gripper
        self.cache_dir = cache_dir
        self.pad_friction = float(pad_friction)
        self.table_friction = float(table_friction)
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not start a PyBullet client (GUI needs a display)" if gui else
                               "could not start a PyBullet DIRECT client")
        cid = self.client
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=cid)
        plane_shape = p.createCollisionShape(p.GEOM_PLANE, planeNormal=[0, 0, 1],
                                             physicsClientId=cid)
        self.plane_id = p.createMultiBody(0.0, plane_shape, physicsClientId=cid)
        p.changeDynamics(self.plane_id, -1, lateralFriction=self.table_friction,
                         physicsClientId=cid)
        urdf = self.gripper.write_urdf(self.cache_dir)
        self.gripper_id = p.loadURDF(str(urdf), basePosition=PARKED_POSITION,
                                     useFixedBase=False, physicsClientId=cid)
        self.finger_links = (LEFT_FINGER_LINK, RIGHT_FINGER_LINK)
        for link in self.finger_links:
            p.changeDynamics(self.gripper_id, link, lateralFriction=self.pad_friction,
                             physicsClientId=cid)
            # Turn off the default joint motor; trials set their own control.
            p.setJointMotorControl2(self.gripper_id, link, p.VELOCITY_CONTROL, force=0,
                                    physicsClientId=cid)
        # The gripper floats: a fixed constraint to the world holds and moves it.
        self.gripper_constraint = p.createConstraint(
            self.gripper_id, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
            PARKED_POSITION, physicsClientId=cid)
        self._object: Optional[_LoadedObject] = None

    # ------------------------------------------------------------------
    def __enter__(self) -> "TrialWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if getattr(self, "client", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:  # already gone
                pass
            self.client = -1

    # ------------------------------------------------------------------
    @property
    def object_id(self) -> int:
        """PyBullet body id of the loaded object (RuntimeError if none)."""
        if self._object is None:
            raise RuntimeError("no object loaded")
        return self._object.body

    @property
    def object_name(self) -> Optional[str]:
        return None if self._object is None else self._object.name

    def set_physics(self, timestep: float, solver_iterations: int) -> None:
        """Set the fixed time step (s) and the number of solver iterations."""
        p.setPhysicsEngineParameter(fixedTimeStep=timestep, numSolverIterations=solver_iterations,
                                    numSubSteps=0, physicsClientId=self.client)

    def load_object(self, model: "ObjectModel") -> int:
        """Load ``model`` as one dynamic multibody (replacing any other object).

        Collision: one convex mesh shape per ``model.collision_paths`` entry, all
        in the model frame, combined into a compound shape. The base's inertial
        frame is the model frame (origin = centre of mass); the inertia tensor's
        diagonal comes from the watertight ``mesh_path`` scaled to ``mass``.
        Returns the body id; loading the same model again is free.
        """
        if self._object is not None and self._object.name == model.name:
            return self._object.body
        cid = self.client
        self.unload_object()
        body, vertices = create_object_body(cid, model, self.cache_dir)
        self.park_gripper()
        state = p.saveState(physicsClientId=cid)
        self._object = _LoadedObject(model.name, body, float(model.friction), vertices, state)
        return body

    def unload_object(self) -> None:
        """Remove the loaded object, if any (the table is then empty)."""
        if self._object is not None:
            p.removeBody(self._object.body, physicsClientId=self.client)
            p.removeState(self._object.clean_state, physicsClientId=self.client)
            self._object = None

    def park_gripper(self) -> None:
        """Move the gripper out of the way (open, at PARKED_POSITION, held there)."""
        cid = self.client
        p.resetBasePositionAndOrientation(self.gripper_id, PARKED_POSITION, (0, 0, 0, 1),
                                          physicsClientId=cid)
        p.resetBaseVelocity(self.gripper_id, (0, 0, 0), (0, 0, 0), physicsClientId=cid)
        p.changeConstraint(self.gripper_constraint, PARKED_POSITION, (0, 0, 0, 1),
                           maxForce=1e4, physicsClientId=cid)
        for link in self.finger_links:
            p.resetJointState(self.gripper_id, link, self.gripper.half_stroke, 0.0,
                              physicsClientId=cid)

    def restore_fresh(self, state: int) -> None:
        """``p.restoreState(state)`` with no contact left over from what ran before.

        restoreState puts back the bodies, the joints and the contact manifolds the state was
        saved with, and leaves every other manifold in place: a trial restored after another
        started with that trial's last contacts (gripper and object, object and table), whose
        cached impulses warm-start the solver and whose points keep the friction they were
        created with (settling's rolling friction, for instance). A marginal grasp's label then
        depended on the trials before it (docs/DESIGN_NOTES.md, "Trials independent of their
        order"). Moving the gripper and the object apart and above the table and running
        collision detection drops every pair and its manifold first; states saved that way hold
        none, so every trial starts with its contacts still to form. Only the trials use it:
        settling keeps ``p.restoreState``, so the stable poses of the committed labels stay
        reproducible."""
        cid = self.client
        p.resetBasePositionAndOrientation(self.gripper_id, PARKED_POSITION, (0, 0, 0, 1), physicsClientId=cid)
        if self._object is not None:
            p.resetBasePositionAndOrientation(self._object.body, OBJECT_APART, (0, 0, 0, 1), physicsClientId=cid)
        p.performCollisionDetection(physicsClientId=cid)
        p.restoreState(state, physicsClientId=cid)

    def require_object(self, model_name: str) -> _LoadedObject:
        """The loaded object record for ``model_name`` (RuntimeError if another is loaded)."""
        if self._object is None or self._object.name != model_name:
            raise RuntimeError(f"object {model_name!r} is not loaded in this world "
                               f"(loaded: {self.object_name!r})")
        return self._object

    def set_object_pose(self, T_world_model: np.ndarray) -> None:
        """Teleport the loaded object (MODEL frame pose in WORLD), at rest."""
        pos, quat = pos_quat(np.asarray(T_world_model, dtype=float))
        p.resetBasePositionAndOrientation(self.object_id, pos, quat, physicsClientId=self.client)
        p.resetBaseVelocity(self.object_id, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def object_pose(self) -> np.ndarray:
        """Current 4x4 pose of the MODEL frame in WORLD."""
        pos, quat = p.getBasePositionAndOrientation(self.object_id, physicsClientId=self.client)
        return _pose_to_matrix(pos, quat)

    def settle(self, model: "ObjectModel", seed: int,
               config: SettleConfig = SettleConfig()) -> StablePose:
        """Drop ``model`` onto the table from a random orientation and let it rest.

        The orientation is a uniformly random rotation drawn from
        ``numpy.random.default_rng(seed)``; the object's lowest point starts
        ``config.drop_height`` above the table with its centre of mass above
        the world origin. The world restarts from a saved clean state, so the
        result depends only on ``(model, seed, config)``.
        """
        cid = self.client
        self.load_object(model)
        obj = self.require_object(model.name)
        p.restoreState(obj.clean_state, physicsClientId=cid)
        self.set_physics(config.timestep, config.solver_iterations)
        rng = np.random.default_rng(seed)
        rot = Rotation.random(random_state=rng)
        z0 = -float((rot.apply(obj.vertices)[:, 2]).min()) + config.drop_height
        p.resetBasePositionAndOrientation(obj.body, (0.0, 0.0, z0), tuple(rot.as_quat()),
                                          physicsClientId=cid)
        p.resetBaseVelocity(obj.body, (0, 0, 0), (0, 0, 0), physicsClientId=cid)
        p.changeDynamics(obj.body, -1, rollingFriction=config.rolling_friction,
                         spinningFriction=config.rolling_friction, physicsClientId=cid)
        at_rest = 0
        steps = 0
        settled = False
        while steps < config.max_steps:
            p.stepSimulation(physicsClientId=cid)
            steps += 1
            lin, ang = p.getBaseVelocity(obj.body, physicsClientId=cid)
            if (np.linalg.norm(lin) < config.lin_vel_tol
                    and np.linalg.norm(ang) < config.ang_vel_tol):
                at_rest += 1
                if at_rest >= config.rest_steps:
                    settled = True
                    break
            else:
                at_rest = 0
        p.changeDynamics(obj.body, -1, rollingFriction=0.0, spinningFriction=0.0,
                         physicsClientId=cid)
        if not settled:
            log.warning("%s (seed %d) did not come to rest in %d steps", model.name, seed, steps)
        return StablePose.from_model_pose(model.name, self.object_pose(), seed, settled, steps)
