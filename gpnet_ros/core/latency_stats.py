"""Counters and latency percentiles of a node's work (ROS-free; nodes publish them)."""
from __future__ import annotations

import threading
from collections import Counter, deque

import numpy as np


class LatencyStats:
    """Thread-safe counts by event name and the last ``window`` latencies (seconds)."""

    def __init__(self, window: int = 500) -> None:
        self._lock = threading.Lock()
        self._counts: Counter = Counter()
        self._latency: deque = deque(maxlen=window)

    def count(self, event: str, n: int = 1) -> None:
        with self._lock:
            self._counts[event] += n

    def record(self, seconds: float) -> None:
        with self._lock:
            self._latency.append(float(seconds))

    def snapshot(self) -> dict:
        """Counts plus latency p50/p95/max in milliseconds over the window (NaN when empty)."""
        with self._lock:
            counts, lat = dict(self._counts), np.array(self._latency)
        out = {k: counts[k] for k in sorted(counts)}
        if len(lat):
            out.update(latency_p50_ms=round(float(np.percentile(lat, 50)) * 1e3, 1),
                       latency_p95_ms=round(float(np.percentile(lat, 95)) * 1e3, 1),
                       latency_max_ms=round(float(lat.max()) * 1e3, 1), latency_samples=len(lat))
        else:
            out.update(latency_p50_ms=float("nan"), latency_p95_ms=float("nan"), latency_max_ms=float("nan"),
                       latency_samples=0)
        return out
