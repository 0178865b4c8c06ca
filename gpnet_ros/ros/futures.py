"""Waiting on rclpy futures from a thread the executor does not own: one helper for a future,
a service call and an action goal, with the timeouts and errors every node uses."""
from __future__ import annotations

import threading


class ServiceUnavailable(RuntimeError):
    """No server answered ``wait_for_service``."""


class ServiceTimeout(RuntimeError):
    """The server matched but no response came in time."""


def wait_future(future, timeout: float) -> bool:
    """Block this thread until ``future`` is done or ``timeout`` s pass; True when done. The
    executor's other threads complete the future."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(timeout) or future.done()


def call_service(client, request, timeout: float, attempts: int = 1, wait_for_server: float = 10.0):
    """The response of ``client`` to ``request``. The request is sent again after
    ``timeout / attempts`` s without an answer (a request sent to a node just respawned, before
    its server matched this client, is lost); only for requests that are safe to repeat.
    Raises ServiceUnavailable or ServiceTimeout (both RuntimeError)."""
    if not client.wait_for_service(timeout_sec=wait_for_server):
        raise ServiceUnavailable(f"service {client.srv_name} not available")
    for _ in range(attempts):
        future = client.call_async(request)
        if wait_future(future, timeout / attempts):
            return future.result()
        client.remove_pending_request(future)
    raise ServiceTimeout(f"service {client.srv_name} timed out")


def send_goal(client, goal, timeout: float, feedback_callback=None):
    """The goal handle of ``goal`` once the server accepted it; None when it rejected it or did
    not answer within ``timeout`` s."""
    send = client.send_goal_async(goal, feedback_callback=feedback_callback)
    if not wait_future(send, timeout) or not send.result().accepted:
        return None
    return send.result()
