"""Cluttered tables in a RobotCell: several objects at once (the clutter-removal benchmark's
layouts), which of them the gripper holds, and taking one away.

Layouts (world frame, metres; the table is z = 0, its centre the world origin, where the
single-object scenes put their object):
  pile:   the objects are dropped one after another from a random orientation at a random
          point of a square ``area`` (30 x 30 cm by default), each from above whatever lies
          there already, and the pile settles after each drop (as objects poured from a box);
  packed: the objects stand upright (their model frame's z up, as loaded) side by side on a
          grid centred on the origin, ``gap`` apart, each turned by a random yaw.
Both are seeded: the same models and seed give the same scene. The cell's single-object
machinery (``RobotCell.world``'s object, the rise monitor) is not used; :class:`ClutterScene`
keeps its own bodies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from gpnet_ros.sim.robot_world import RobotCell
from gpnet_ros.sim.world import SettleConfig, create_object_body

#: Side of the square the pile is dropped into, metres (the benchmark's 30 x 30 cm).
PILE_AREA = 0.30

#: Layouts of :meth:`ClutterScene.build`.
LAYOUTS = ("pile", "packed")
#: Physics steps a cluttered scene may take to come to rest after an object is taken away or an
#: attempt pushed it (the in-process protocol and sim_robot alike).
SETTLE_STEPS = 600


@dataclass(eq=False)
class SceneObject:
    """One object of a cluttered scene: its model (gpnet_ros.objects ObjectModel) and body; two
    are equal only when they are the same object."""

    name: str
    body: int
    model: object
    vertices: np.ndarray   # (V, 3) mesh vertices, model frame


class ClutterScene:
    """The objects of one cluttered table in ``cell`` (its PyBullet client)."""

    def __init__(self, cell: RobotCell) -> None:
        self.cell = cell
        self.objects: list[SceneObject] = []

    @property
    def client(self) -> int:
        return self.cell.client

    # -- building scenes ------------------------------------------------------------------
    def clear(self) -> None:
        """Remove every object of the scene."""
        for o in self.objects:
            p.removeBody(o.body, physicsClientId=self.client)
        self.objects = []

    def _start(self) -> None:
        """An empty table (no scene objects, not the cell's single object), the arm at home."""
        self.clear()
        self.cell.clear_object()
        self.cell.reset_robot(self.cell.q_home)

    def build(self, layout: str, models: list, seed: int) -> list[SceneObject]:
        """A ``layout`` ('pile' or 'packed') of ``models``; objects that fell off the table while
        it settled are taken away. Returns the objects on the table."""
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        (self.pile if layout == "pile" else self.packed)(models, seed)
        self.remove_fallen()
        return list(self.objects)

    def _add(self, model) -> SceneObject:
        body, vertices = create_object_body(self.client, model, self.cell.world.cache_dir)
        obj = SceneObject(model.name, body, model, vertices)
        self.objects.append(obj)
        return obj

    def pile(self, models: list, seed: int, area: float = PILE_AREA, clearance: float = 0.02,
             max_steps: int = 2000) -> list[SceneObject]:
        """A pile of ``models`` (see the module docstring); returns the objects in drop order."""
        self._start()
        rng = np.random.default_rng(seed)
        for model in models:
            obj = self._add(model)
            rot = Rotation.random(random_state=rng)
            xy = rng.uniform(-area / 2, area / 2, 2)
            top = max([self._top(o) for o in self.objects[:-1]] or [0.0])
            z = top + clearance - float(rot.apply(obj.vertices)[:, 2].min())
            self._set_pose(obj, (float(xy[0]), float(xy[1]), z), rot.as_quat())
            self.settle(max_steps)
        return list(self.objects)

    def packed(self, models: list, seed: int, gap: float = 0.01, max_steps: int = 2000) -> list[SceneObject]:
        """The ``models`` upright side by side (see the module docstring)."""
        self._start()
        rng = np.random.default_rng(seed)
        objs = [self._add(m) for m in models]
        cols = max(1, math.ceil(math.sqrt(len(objs))))
        pitch = max(float(np.ptp(o.vertices[:, :2], axis=0).max()) for o in objs) * math.sqrt(2) + gap
        for i, obj in enumerate(objs):
            r, c = divmod(i, cols)
            rows = math.ceil(len(objs) / cols)
            x, y = (c - (cols - 1) / 2) * pitch, (r - (rows - 1) / 2) * pitch
            rot = Rotation.from_euler("z", rng.uniform(-math.pi, math.pi))
            z = 0.001 - float(rot.apply(obj.vertices)[:, 2].min())
            self._set_pose(obj, (x, y, z), rot.as_quat())
        self.settle(max_steps)
        return objs

    def _set_pose(self, obj: SceneObject, pos, quat) -> None:
        p.resetBasePositionAndOrientation(obj.body, tuple(float(v) for v in pos), tuple(float(v) for v in quat),
                                          physicsClientId=self.client)
        p.resetBaseVelocity(obj.body, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def _top(self, obj: SceneObject) -> float:
        """Highest point of ``obj`` now (world z)."""
        return float((obj.vertices @ self.pose(obj)[:3, :3].T)[:, 2].max() + self.pose(obj)[2, 3])

    def settle(self, max_steps: int = 2000, lin_tol: float = 2e-3, ang_tol: float = 2e-2,
               rest_steps: int = 30, rolling_friction: float = SettleConfig.rolling_friction) -> bool:
        """Step the physics until every object rests ``rest_steps`` steps in a row (True) or
        ``max_steps`` passed (False). The arm holds its pose. As in a single object's drop
        (``TrialWorld.settle``), rolling and spinning friction act only while settling, so that
        round objects stop rolling; grasping runs without."""
        cell = self.cell
        cell.world.set_physics(cell.config.timestep, cell.config.solver_iterations)
        self._rolling(rolling_friction)
        try:
            return self._step_until_rest(max_steps, lin_tol, ang_tol, rest_steps)
        finally:
            self._rolling(0.0)

    def _rolling(self, friction: float) -> None:
        for o in self.objects:
            p.changeDynamics(o.body, -1, rollingFriction=friction, spinningFriction=friction,
                             physicsClientId=self.client)

    def _step_until_rest(self, max_steps: int, lin_tol: float, ang_tol: float, rest_steps: int) -> bool:
        at_rest = 0
        for _ in range(max_steps):
            p.stepSimulation(physicsClientId=self.client)
            moving = False
            for o in self.objects:
                lin, ang = p.getBaseVelocity(o.body, physicsClientId=self.client)
                if np.linalg.norm(lin) > lin_tol or np.linalg.norm(ang) > ang_tol:
                    moving = True
                    break
            at_rest = 0 if moving else at_rest + 1
            if at_rest >= rest_steps:
                return True
        return False

    # -- reading and changing the scene ---------------------------------------------------
    def pose(self, obj: SceneObject) -> np.ndarray:
        """T_world_model (4, 4) of ``obj`` now."""
        pos, quat = p.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        T = np.eye(4)
        T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        T[:3, 3] = pos
        return T

    def on_table(self, area: float = PILE_AREA, margin: float = 0.10, max_height: float = 0.20) -> list[SceneObject]:
        """The objects still on the table: centre within ``area`` / 2 + ``margin`` of the
        table's centre and below ``max_height``."""
        return [o for o in self.objects if self.within_table(self.pose(o)[:3, 3], area, margin, max_height)]

    @staticmethod
    def within_table(t: np.ndarray, area: float = PILE_AREA, margin: float = 0.10, max_height: float = 0.20) -> bool:
        """World point ``t`` (3,) lies within ``area`` / 2 + ``margin`` of the table's centre,
        below ``max_height``."""
        return bool(abs(t[0]) <= area / 2 + margin and abs(t[1]) <= area / 2 + margin and t[2] < max_height)

    def held(self) -> SceneObject | None:
        """The object both fingers of the gripper touch, or None."""
        cell = self.cell
        for o in self.objects:
            if all(p.getContactPoints(cell.robot, o.body, link, -1, physicsClientId=self.client)
                   for link in cell.finger_links):
                return o
        return None

    def remove_fallen(self, keep: SceneObject | None = None) -> list[SceneObject]:
        """Take away the objects no longer on the table (knocked off, fallen off), except
        ``keep``; returns them."""
        on_table = self.on_table()
        gone = [o for o in self.objects if o not in on_table and o is not keep]
        for o in gone:
            self.remove(o)
        return gone

    def remove(self, obj: SceneObject) -> None:
        """Take ``obj`` out of the scene (the protocol drops it outside the table area)."""
        p.removeBody(obj.body, physicsClientId=self.client)
        self.objects = [o for o in self.objects if o.body != obj.body]
