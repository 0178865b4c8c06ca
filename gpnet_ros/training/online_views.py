"""Training clouds rendered online from the objects' meshes, in worker processes beside the step.

Cloud ``i`` of step ``s`` is a function of (seed, s, i) only: one generator seeded with them
picks the object, the camera (the dataset's hemisphere distribution, gpnet_ros.sim.views) and
the depth noise, then the sample's points and proposals (gpnet_ros.model.training_data). So
whichever worker renders it, and whether the run was resumed or not, a step sees the same
clouds. No view is stored; each worker keeps the renderers of the objects it drew last.

:class:`SamplePrefetcher` keeps ``ahead`` steps of samples in flight in a pool of spawned
processes (PyBullet and torch stay out of each other's way), so the training step waits only
when rendering falls behind; it counts the seconds it waited.
"""
from __future__ import annotations

import collections
import multiprocessing
import time
from dataclasses import dataclass, field

import numpy as np

from gpnet_ros.core.cell_defaults import DEPTH_NOISE_STD
from gpnet_ros.model.gpnet import GPNetConfig
from gpnet_ros.model.training_data import CloudSample, ObjectData, sample_from_cloud

#: Depth noise of the online views, metres (std along the ray): the cell camera's, as sim_robot's.
DEPTH_NOISE = DEPTH_NOISE_STD


@dataclass(frozen=True)
class OnlineViewConfig:
    """How online views are drawn: the stored views' camera distribution and intrinsics
    (gpnet_ros.sim.views defaults), depth noise, at least ``min_points`` points a view.
    ``cameras``: camera-model presets (gpnet_ros.sim.depth_camera, e.g. ``("ideal", "d435@424x240",
    "dex")``), one drawn per view from its generator, rendered with its intrinsics and noise;
    empty: the cell camera's intrinsics with ``depth_noise_std`` (the views before the presets).
    ``extrinsic_error``: (metres, degrees): every cloud is carried through a hand-eye error drawn
    per view, uniform up to those sizes, random axes (:func:`believed_cloud`); empty: none."""

    depth_noise_std: float = DEPTH_NOISE
    cameras: tuple[str, ...] = ()
    extrinsic_error: tuple[float, ...] = ()
    min_points: int = 50
    cache_objects: int = 16          # renderers a worker keeps (one PyBullet client each)


@dataclass
class _Renderers:
    """A worker's renderers and look-at targets by object name, the least recently used closed."""

    capacity: int
    items: collections.OrderedDict = field(default_factory=collections.OrderedDict)

    def get(self, obj: ObjectData):
        from gpnet_ros.sim.views import ViewRenderer, view_target

        if obj.name in self.items:
            self.items.move_to_end(obj.name)
            return self.items[obj.name]
        src = obj.render
        entry = (ViewRenderer(src.mesh_path, src.T_world_model),
                 view_target(src.mesh_path, src.T_world_model, src.T_world_object))
        self.items[obj.name] = entry
        while len(self.items) > self.capacity:
            self.items.popitem(last=False)[1][0].close()
        return entry


def render_cloud(obj: ObjectData, rng: np.random.Generator, views: OnlineViewConfig,
                 renderers: _Renderers) -> np.ndarray:
    """One online view (N, 3) of ``obj`` in its object frame, camera (and preset) and noise drawn
    from ``rng``."""
    renderer, target = renderers.get(obj)
    view = _render(obj, rng, views, renderer, target)
    if views.extrinsic_error and len(view.points):
        return believed_cloud(view.points.astype(float), view.T_object_camera, views.extrinsic_error, rng)
    return view.points.astype(float)


def believed_cloud(points: np.ndarray, T_object_camera: np.ndarray, sizes: tuple[float, ...],
                   rng: np.random.Generator) -> np.ndarray:
    """``points`` (N, 3, object frame, seen by the camera at ``T_object_camera``) where a robot
    whose camera pose is off by a hand-eye error (gpnet_ros.sim.depth_camera.HandEyeError, sizes
    drawn uniformly up to ``sizes`` = (metres, degrees), axes from ``rng``) places them:
    ``T_oc E^-1 T_oc^-1 p`` with ``E = T_believed_real``."""
    from gpnet_ros.sim.depth_camera import HandEyeError

    error = HandEyeError(float(rng.uniform(0.0, sizes[0])), float(rng.uniform(0.0, sizes[1])),
                         int(rng.integers(2 ** 31)))
    T = T_object_camera @ np.linalg.inv(error.matrix()) @ np.linalg.inv(T_object_camera)
    return points @ T[:3, :3].T + T[:3, 3]


def _render(obj: ObjectData, rng: np.random.Generator, views: OnlineViewConfig, renderer, target):
    """One random view of ``obj`` through a preset drawn from ``views.cameras`` (or the cell
    camera with ``views.depth_noise_std``)."""
    from gpnet_ros.sim.views import CameraIntrinsics, render_random_view

    if views.cameras:
        from gpnet_ros.sim.depth_camera import camera_model

        sensor = camera_model(views.cameras[int(rng.integers(len(views.cameras)))])
        view = render_random_view(renderer, target, obj.render.T_world_object, rng, sensor.intrinsics(),
                                  0.0, views.min_points, sensor=sensor)
    else:
        view = render_random_view(renderer, target, obj.render.T_world_object, rng, CameraIntrinsics(),
                                  views.depth_noise_std, views.min_points)
    return view


def online_sample(objects: list[ObjectData], seed: int, step: int, index: int, config, model_config: GPNetConfig,
                  views: OnlineViewConfig, renderers: _Renderers) -> CloudSample:
    """Cloud ``index`` of step ``step``: a function of (seed, step, index) only."""
    rng = np.random.default_rng([seed, step, index])
    for _ in range(1000):  # a view with too few points or no proposal: draw again
        obj = objects[rng.integers(len(objects))]
        s = sample_from_cloud(obj, render_cloud(obj, rng, views, renderers), model_config.num_points,
                              config.num_contacts, model_config.proposals, rng, config.augment, config.num_ap,
                              config.num_reg)
        if s is not None:
            return s
    raise RuntimeError("1000 online views gave no usable training cloud")


_worker: dict = {}


def _init_worker(objects, seed, config, model_config, views) -> None:
    import torch

    torch.set_num_threads(1)
    _worker.update(objects=objects, seed=seed, config=config, model_config=model_config, views=views,
                   renderers=_Renderers(views.cache_objects))


def _work(job: tuple[int, int]) -> CloudSample:
    w = _worker
    return online_sample(w["objects"], w["seed"], job[0], job[1], w["config"], w["model_config"], w["views"],
                         w["renderers"])


class SamplePrefetcher:
    """``batch(step)`` returns the clouds ``indices`` of ``step``, rendered ahead by ``workers``
    processes; steps must be asked for in order from ``start``. ``waited_s``: seconds the caller
    spent waiting for samples. Use as a context manager (the pool is closed at the end)."""

    def __init__(self, objects: list[ObjectData], seed: int, config, model_config: GPNetConfig, indices: range,
                 start: int, stop: int, views: OnlineViewConfig = OnlineViewConfig(), workers: int = 1,
                 ahead: int = 2) -> None:
        self._indices, self._next, self._stop, self._ahead = indices, start, stop, max(1, ahead)
        self._pending: collections.deque = collections.deque()
        self._pool = multiprocessing.get_context("spawn").Pool(
            max(1, workers), _init_worker, (objects, seed, config, model_config, views))
        self.waited_s = 0.0
        self._fill()

    def _fill(self) -> None:
        while len(self._pending) < self._ahead and self._next < self._stop:
            self._pending.append((self._next, [self._pool.apply_async(_work, ((self._next, i),))
                                               for i in self._indices]))
            self._next += 1

    def batch(self, step: int) -> list[CloudSample]:
        if not self._pending or self._pending[0][0] != step:
            raise ValueError(f"step {step} asked for out of order")
        t = time.perf_counter()
        _, jobs = self._pending.popleft()
        out = [j.get() for j in jobs]
        self.waited_s += time.perf_counter() - t
        self._fill()
        return out

    def close(self, timeout: float = 10.0) -> None:
        """Let the samples still being rendered (at most ``ahead`` steps) finish, then close the
        pool; terminate it only if they take longer than ``timeout`` s. Terminating at once
        could kill a worker while it held the result queue's lock (writing a sample), and the
        pool's own shutdown then waited on that lock for ever (a make test run hung there)."""
        deadline = time.perf_counter() + timeout
        for _, jobs in self._pending:
            for job in jobs:
                job.wait(max(0.0, deadline - time.perf_counter()))
        done = all(job.ready() for _, jobs in self._pending for job in jobs)
        self._pending.clear()
        if done:
            self._pool.close()
        else:
            self._pool.terminate()
        self._pool.join()

    def __enter__(self) -> "SamplePrefetcher":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
