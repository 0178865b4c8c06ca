"""One way to declare a node's parameters: name, default (whose type is the parameter's type),
description, an optional inclusive range for numbers, and read-only for values read once at
start-up (a change at run time is then refused by rclpy, not silently ignored). The values come
back as a :class:`ParameterValues` that follows accepted run-time changes, so a node reads
``params["name"]`` and never spells a ``get_parameter("name")``."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Iterator, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.range is None:
            return d
        low, high = self.range
        if isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
        elif isinstance(self.default, int) and not isinstance(self.default, bool):
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            raise TypeError(f"parameter {self.name}: a range needs a float or int default, got {self.default!r}")
        return d


class ParameterValues(Mapping):
    """A node's declared parameters by name: the start-up values (defaults or overrides), updated
    after every change the node accepts at run time (rclpy's post-set callback)."""

    def __init__(self, node, names: Sequence[str]) -> None:
        self._values = {n: node.get_parameter(n).value for n in names}
        node.add_post_set_parameters_callback(self._accepted)

    def _accepted(self, params) -> None:
        for p in params:
            if p.name in self._values:
                self._values[p.name] = p.value

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)


def declare_parameters(node, params: Sequence[Param]) -> ParameterValues:
    """Declare ``params`` on ``node``; returns their values by name, kept current."""
    for p in params:
        node.declare_parameter(p.name, p.default, p.descriptor())
    return ParameterValues(node, [p.name for p in params])
