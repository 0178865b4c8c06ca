"""Why ThreadSafeActionClient overrides rclpy's ActionClient (ros2/rclpy#1123), pinned.

rclpy's ActionClient sends a request and only then records its future. When the executor's
thread takes the response in between, it is dropped ("Ignoring unexpected ... response") and the
future never completes. The window is small; here a proxy of the client's rcl handle holds each
send until the executor has taken the response, so it is certain. The goal path goes through
send_goal_async; the result and cancel paths through the goal handle's public get_result_async /
cancel_goal_async, which call the client's private _get_result_async / _cancel_goal_async: no
public hook exists, hence the overrides. The plain ActionClient cases fail once an rclpy that
locks those paths itself is installed: then the overrides can go.
"""
from __future__ import annotations

import threading

import pytest

from gpnet_ros.ros.action_client import ThreadSafeActionClient

pytestmark = pytest.mark.ros

KINDS = ("goal", "cancel", "result")


class _HeldSends:
    """An rcl action client handle whose armed send_*_request returns only after the response to
    it has been taken (by the executor's thread), up to 5 s."""

    def __init__(self, handle) -> None:
        self._handle = handle
        self.armed: set[str] = set()
        self._taken = {k: threading.Event() for k in KINDS}
        for kind in KINDS:
            setattr(self, f"send_{kind}_request", self._sender(kind))
            setattr(self, f"take_{kind}_response", self._taker(kind))

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def _sender(self, kind):
        def send(request):
            self._taken[kind].clear()
            sequence = getattr(self._handle, f"send_{kind}_request")(request)
            if kind in self.armed:
                self._taken[kind].wait(5.0)
            return sequence
        return send

    def _taker(self, kind):
        def take(response_type):
            taken = getattr(self._handle, f"take_{kind}_response")(response_type)
            if all(taken):
                self._taken[kind].set()
            return taken
        return take


@pytest.fixture
def gripper_action(ros_node):
    """(make_client(cls) -> (client, held handle), release the running goal) with a GripperCommand
    server whose goals run until released; each node spins on its own executor thread."""
    import rclpy
    from control_msgs.action import GripperCommand
    from rclpy.action import ActionServer, CancelResponse
    from rclpy.executors import MultiThreadedExecutor

    release = threading.Event()

    def execute(goal_handle):
        release.wait(10.0)
        goal_handle.succeed()
        return GripperCommand.Result(reached_goal=True)

    nodes, executors, threads = [], [], []
    stop = threading.Event()

    def spin(node):
        # spun in steps until told to stop, then shut down: shutting an executor down while its
        # thread is inside spin() raced rclpy's own guard condition (an InvalidHandle warning)
        executor = MultiThreadedExecutor(num_threads=2, context=ros_node.context)
        executor.add_node(node)

        def run():
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        nodes.append(node)
        executors.append(executor)
        threads.append(thread)

    server_node = rclpy.create_node("gripper_server", context=ros_node.context)
    server = ActionServer(server_node, GripperCommand, "gripper_cmd", execute_callback=execute,
                          cancel_callback=lambda _: CancelResponse.ACCEPT)
    spin(server_node)

    def make_client(cls):
        node = rclpy.create_node(f"gripper_client_{len(nodes)}", context=ros_node.context)
        client = cls(node, GripperCommand, "gripper_cmd")
        held = _HeldSends(client._client_handle)
        client._client_handle = held
        spin(node)
        assert client.wait_for_server(timeout_sec=20.0)
        return client, held

    yield make_client, release
    release.set()
    stop.set()
    for thread in threads:
        thread.join(timeout=5.0)
    for executor in executors:
        executor.shutdown(timeout_sec=2.0)
    server.destroy()
    for node in nodes:
        node.destroy_node()


def _request(kind: str, client, held, release: threading.Event):
    """The future of a ``kind`` request sent (from this thread, not the executor's) with the
    response taken before rclpy records the future (a result comes once the goal is released)."""
    from control_msgs.action import GripperCommand

    goal = GripperCommand.Goal()
    if kind == "goal":
        held.armed.add("goal")
        return client.send_goal_async(goal)
    handle = _wait(client.send_goal_async(goal), 20.0)
    assert handle is not None and handle.accepted
    held.armed.add(kind)
    if kind == "cancel":
        return handle.cancel_goal_async()
    release.set()
    return handle.get_result_async()


def _response(gripper_action, client_class, kind: str, timeout: float):
    """The response to a ``kind`` request of a ``client_class`` client taken before its future
    was recorded; None when it did not come within ``timeout`` s."""
    make_client, release = gripper_action
    client, held = make_client(client_class)
    future = _request(kind, client, held, release)
    release.set()
    return _wait(future, timeout)


def _wait(future, timeout: float):
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return future.result() if done.wait(timeout) else None


@pytest.mark.parametrize("kind", KINDS)
def test_thread_safe_client_gets_a_response_taken_before_its_future_was_recorded(gripper_action, kind):
    assert _response(gripper_action, ThreadSafeActionClient, kind, 10.0) is not None, f"the {kind} response was lost"


@pytest.mark.parametrize("kind", KINDS)
def test_plain_rclpy_client_loses_that_response(gripper_action, kind):
    from rclpy.action import ActionClient

    assert _response(gripper_action, ActionClient, kind, 2.0) is None, (
        f"rclpy's ActionClient no longer loses a {kind} response taken before its future is recorded: "
        "ThreadSafeActionClient's overrides (gpnet_ros/ros/action_client.py) can go")
