"""Shared fixtures. ROS tests get their own ROS_DOMAIN_ID per test (localhost-only discovery),
so parallel runs and earlier tests are never heard."""
from __future__ import annotations

import itertools
import os

import pytest

from gpnet_ros.launch.processes import ensure_ament_prefix

ensure_ament_prefix()  # `pytest` run by hand in .venv: the venv is the ROS prefix


def _domain_range() -> tuple[int, int]:
    """ROS_DOMAIN_IDs this run may use: GPNET_TEST_DOMAINS="LO-HI" (two suites run side by side
    on one machine each take their own range), else 1..101 (below 102 no participant port can
    fall in Linux's ephemeral range)."""
    lo, _, hi = os.environ.get("GPNET_TEST_DOMAINS", "1-101").partition("-")
    return int(lo), int(hi or lo)


_LO, _HI = _domain_range()
_domains = itertools.count((os.getpid() % 20) * 5)


@pytest.fixture
def ros_domain() -> int:
    """A ROS_DOMAIN_ID not used by any other test of this run (in ``_domain_range()``)."""
    return _LO + next(_domains) % (_HI - _LO + 1)


@pytest.fixture
def ros_node(ros_domain):
    """An rclpy node in its own context on ``ros_domain``; torn down after the test."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = rclpy.create_node(f"test_node_{ros_domain}", context=context)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.executor_for_test = executor
    yield node
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()


def spin_until(node, predicate, timeout: float) -> bool:
    """Spin ``node``'s test executor until ``predicate()`` is true or ``timeout`` s pass."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        node.executor_for_test.spin_once(timeout_sec=0.05)
    return bool(predicate())
