"""Notice that the node serving a topic died or restarted while a caller waits on it.

A request waiting on a node that was killed never gets an answer: the DDS graph is the only
witness. A restarted node shows up at once as a new endpoint of the same node name; a node
that is gone and not restarted drops out of the graph when its DDS lease expires.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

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

    def lost(self) -> str:
        """"" while every publisher seen at the start is still there and none of their nodes
        started again; else a reason naming the node. Looks at the graph at most every ``period`` s."""
        if self._answer or time.monotonic() - self._checked < self._period:
            return self._answer
        self._checked = time.monotonic()
        now = publishers(self._node, self._topic)
        if not self._start:  # not discovered at the start: watch the first ones that show up
            self._start = now
            return ""
        self._answer = self._lost(now)
        return self._answer

    def _lost(self, now: set[Endpoint]) -> str:
        # a node name may hold a dead process's endpoints until their lease expires beside the
        # live ones: it is gone only when none of its endpoints seen at the start is left
        for name in sorted({ep.node for ep in self._start}):
            if any(o.node == name for o in now - self._start):
                return f"{name} restarted"
            if not any(ep.node == name for ep in now & self._start):
                return f"{name} went away"
        return ""
