"""A tree of coordinate frames, as tf2 keeps one: each frame has one parent; a lookup composes
the transforms along the path between two frames. ROS-free (gpnet_ros.ros.tf_buffer feeds it
from /tf and /tf_static).

Convention (tf2's): ``set(parent, child, T)`` stores T_parent_child, which maps points in
``child`` into ``parent``; ``lookup(target, source)`` returns T_target_source. Only the latest
transform of each edge is kept (no interpolation in time): static edges never change, dynamic
ones (the arm's joints) are the newest received. (4,4) matrices, metres.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np


class TransformLookupError(LookupError):
    """A frame is unknown, or two frames are not connected; the message says which."""


@dataclass
class _Edge:
    parent: str
    T: np.ndarray           # T_parent_child
    stamp: float            # seconds (message stamp)
    static: bool


class TransformTree:
    """Thread-safe: ROS callbacks write, planner threads read."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}   # child -> edge to its parent
        self._lock = threading.Lock()

    def set(self, parent: str, child: str, T: np.ndarray, stamp: float = 0.0, static: bool = False) -> None:
        if not parent or not child or parent == child:
            raise ValueError(f"a transform needs two different frame names, got '{parent}' -> '{child}'")
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"transform {parent} -> {child} is not a finite (4,4) matrix")
        with self._lock:
            self._edges[child] = _Edge(parent, T.copy(), float(stamp), bool(static))

    def stamp(self, child: str) -> float | None:
        """Stamp (s) of the newest transform into ``child``; None when there is none."""
        with self._lock:
            edge = self._edges.get(child)
        return None if edge is None else edge.stamp

    def frames(self) -> set[str]:
        with self._lock:
            return self._frames()

    def _frames(self) -> set[str]:   # caller holds the lock
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def _path_to_root(self, frame: str) -> list[str]:
        path, seen = [frame], {frame}
        while (edge := self._edges.get(path[-1])) is not None:
            if edge.parent in seen:
                raise TransformLookupError(f"the transforms of '{frame}' form a loop through '{edge.parent}'")
            path.append(edge.parent)
            seen.add(edge.parent)
        return path

    def lookup(self, target: str, source: str) -> np.ndarray:
        """T_target_source (4,4); raises TransformLookupError for an unknown or unconnected frame."""
        with self._lock:
            known = self._frames()
            for name in (target, source):
                if name not in known:
                    raise TransformLookupError(
                        f"frame '{name}' does not exist (known frames: {sorted(known) or 'none'})")
            if target == source:
                return np.eye(4)
            up_s, up_t = self._path_to_root(source), self._path_to_root(target)
            on_target_path = set(up_t)
            common = next((f for f in up_s if f in on_target_path), None)
            if common is None:
                raise TransformLookupError(
                    f"frames '{target}' and '{source}' are not connected (roots '{up_t[-1]}' and '{up_s[-1]}')")
            T_common_source = np.eye(4)
            for child in up_s[:up_s.index(common)]:   # source up to the common ancestor
                T_common_source = self._edges[child].T @ T_common_source
            T_common_target = np.eye(4)
            for child in up_t[:up_t.index(common)]:
                T_common_target = self._edges[child].T @ T_common_target
        return np.linalg.inv(T_common_target) @ T_common_source

    def can_transform(self, target: str, source: str) -> bool:
        try:
            self.lookup(target, source)
            return True
        except TransformLookupError:
            return False
