"""LatestWorker: newest item wins, stale items are dropped and counted, errors do not kill it."""
from __future__ import annotations

import threading
import time

from gpnet_ros.core.latency_stats import LatencyStats
from gpnet_ros.core.latest_worker import LatestWorker


def _wait(pred, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not pred():
        time.sleep(0.005)
    return pred()


def test_backlog_keeps_only_the_newest():
    gate, started = threading.Event(), threading.Event()
    seen, dropped = [], []

    def handle(x):
        if x == 0:
            started.set()
            gate.wait(5)
        seen.append(x)

    w = LatestWorker(handle, lambda: dropped.append(1))
    w.submit(0)
    assert started.wait(5)
    for i in range(1, 11):       # arrive while 0 is being processed
        w.submit(i)
    gate.set()
    assert _wait(lambda: w.idle() and len(seen) == 2)
    assert seen == [0, 10] and len(dropped) == 9
    w.stop()


def test_a_failing_item_does_not_stop_the_worker():
    seen = []

    def handle(x):
        if x == "bad":
            raise RuntimeError("boom")
        seen.append(x)

    w = LatestWorker(handle)
    w.submit("bad")
    assert _wait(w.idle)
    w.submit("good")
    assert _wait(lambda: seen == ["good"])
    w.stop()


def test_latency_stats_percentiles():
    s = LatencyStats(window=100)
    assert s.snapshot()["latency_samples"] == 0
    for ms in range(1, 201):
        s.record(ms / 1e3)
    s.count("a")
    s.count("a")
    snap = s.snapshot()
    assert snap["a"] == 2 and snap["latency_samples"] == 100
    assert snap["latency_p50_ms"] == 150.5 and snap["latency_max_ms"] == 200.0


def test_state_counts_every_item_once():
    """submitted == handled + dropped + pending + busy in every snapshot, failures counted."""
    gate, started = threading.Event(), threading.Event()

    def handle(x):
        if x == 0:
            started.set()
            gate.wait(5)
        if x == "bad":
            raise RuntimeError("boom")

    w = LatestWorker(handle)
    w.submit(0)
    assert started.wait(5)
    for i in range(1, 6):
        w.submit(i)
    s = w.state()
    assert (s.submitted, s.handled, s.dropped, s.pending, s.busy) == (6, 0, 4, 1, 1) and s.in_flight == 2
    gate.set()
    assert _wait(lambda: w.state().handled == 2)
    w.submit("bad")
    assert _wait(lambda: w.idle() and w.state().handled == 3)
    s = w.state()
    assert s.submitted == s.handled + s.dropped + s.in_flight == 7 and s.failed == 1
    assert w.state().counters("clouds") == {"clouds_received": 7, "clouds_dropped_stale": 4, "clouds_answered": 2,
                                            "clouds_failed": 1, "clouds_pending": 0, "clouds_in_progress": 0}
    w.stop()
