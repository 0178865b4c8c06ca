"""RecentByKey (grasp_server's per-stamp tables, obstacles and scenes): bounded, newest last,
waitable for a key that arrives from another thread."""
import threading

import pytest

from gpnet_ros.core.recent_cache import RecentByKey


def test_keeps_the_newest_and_the_latest():
    cache = RecentByKey(capacity=3)
    assert cache.latest() is None and cache.get("a") is None
    for i, key in enumerate("abcd"):
        cache.put(key, i)
    assert len(cache) == 3 and cache.get("a") is None and cache.get("d") == 3 and cache.latest() == 3
    cache.put("b", 10)   # replaced under its key; the latest is what was put last
    assert cache.get("b") == 10 and cache.latest() == 10 and len(cache) == 3
    with pytest.raises(ValueError, match="capacity"):
        RecentByKey(0)


def test_waits_for_a_key_put_by_another_thread():
    cache = RecentByKey()
    timer = threading.Timer(0.05, cache.put, ("frame", "plane"))
    timer.start()
    try:
        assert cache.get("frame", timeout=10.0) == "plane"
    finally:
        timer.join()
    assert cache.get("missing", timeout=0.01) is None
