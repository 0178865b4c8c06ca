"""RecentByKey: the newest few values by key, thread-safe, with waiting for a key to arrive.

grasp_server keeps the table planes, obstacle clouds and scenes it heard by (frame, stamp), so a
cloud is planned with the plane and obstacles of its own stamp, which may arrive just after it."""
from __future__ import annotations

import threading
from typing import Generic, Hashable, TypeVar

V = TypeVar("V")


class RecentByKey(Generic[V]):
    """At most ``capacity`` values, the oldest put first dropped; ``latest()`` is the last put."""

    def __init__(self, capacity: int = 16) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self._capacity = capacity
        self._items: dict[Hashable, V] = {}
        self._latest: V | None = None
        self._cond = threading.Condition()

    def put(self, key: Hashable, value: V) -> None:
        """Keep ``value`` under ``key`` (replacing one there) and wake every waiter."""
        with self._cond:
            self._items[key] = value
            self._latest = value
            while len(self._items) > self._capacity:
                self._items.pop(next(iter(self._items)))
            self._cond.notify_all()

    def get(self, key: Hashable, timeout: float = 0.0) -> V | None:
        """The value under ``key``, waiting up to ``timeout`` s for it to be put; None if none came."""
        with self._cond:
            if timeout > 0:
                self._cond.wait_for(lambda: key in self._items, timeout)
            return self._items.get(key)

    def latest(self) -> V | None:
        """The value put last (under any key), or None before the first."""
        with self._cond:
            return self._latest

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)
