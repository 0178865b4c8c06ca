"""Notice that the node serving a topic died or restarted while a caller waits on it.

A request waiting on a node that was killed never gets an answer: the DDS graph is the only
witness. A restarted node shows up at once as a new endpoint of the same node name; a node
that is gone and not restarted drops out of the graph when its DDS lease expires.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the decision (lost_reason) needs no ROS
    from rclpy.node import Node


@dataclass(frozen=True)
class Endpoint:
    gid: bytes
    node: str   # fully qualified node name, e.g. "/grasp_server"


def publishers(node: Node, topic: str) -> set[Endpoint]:
    """The publishers of ``topic`` (resolved against ``node``'s namespace) in the graph now."""
    resolved = node.resolve_topic_name(topic)
    out = set()
    for info in node.get_publishers_info_by_topic(resolved):
        ns = info.node_namespace.rstrip("/")
        out.add(Endpoint(bytes(info.endpoint_gid), f"{ns}/{info.node_name}"))
    return out


class EndpointWatch:
    """Snapshot of a topic's publishers; ``lost()`` says why the ones seen at the start are gone.

    Only what was there at the start counts (or, when nothing was, the first that show up): a
    publisher that joins later under another node name (a second planner, a recorder) is not a
    loss.
    """

    def __init__(self, node: Node, topic: str, period: float = 0.5) -> None:
        self._node, self._topic, self._period = node, topic, period
        self._start = publishers(node, topic)
        self._checked, self._answer = time.monotonic(), ""

    @property
    def watched(self) -> bool:
        return bool(self._start)

    def lost(self, fresh: bool = False) -> str:
        """"" while every publisher seen at the start is still there and none of their nodes
        started again; else a reason naming the node. Looks at the graph at most every ``period`` s
        (``fresh``: now)."""
        if self._answer or (not fresh and time.monotonic() - self._checked < self._period):
            return self._answer
        self._checked = time.monotonic()
        now = publishers(self._node, self._topic)
        if not any(_named(e) for e in self._start):  # nothing (named) at the start: watch what shows up
            self._start = now
            return ""
        self._answer = self._lost(now)
        return self._answer

    def _lost(self, now: set[Endpoint]) -> str:
        return lost_reason(self._start, now)


def lost_reason(start: set[Endpoint], now: set[Endpoint]) -> str:
    """Why the named nodes publishing in ``start`` are not all there any more in ``now``, or "".

    Endpoints are told apart by GID. A node's name may reach the graph after its endpoints (it is
    "_NODE_NAME_UNKNOWN_" meanwhile), and a dead process's endpoints may stay beside a new one's
    until their lease expires: a node is gone only when none of its endpoints seen at the start is
    left, and restarted when an endpoint not seen at the start has its name.
    """
    start_gids = {e.gid for e in start}
    now_gids = {e.gid for e in now}
    for name in sorted({e.node for e in start if _named(e)}):
        if any(e.node == name and e.gid not in start_gids for e in now):
            return f"{name} restarted"
        mine = {e.gid for e in start if e.node == name} | {e.gid for e in now if e.node == name}
        if not mine & start_gids & now_gids:
            return f"{name} went away"
    return ""


def _named(endpoint: Endpoint) -> bool:
    return "_NODE_NAME_UNKNOWN_" not in endpoint.node
