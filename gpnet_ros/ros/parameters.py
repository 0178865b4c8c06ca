"""One way to declare a node's parameters: name, default (whose type is the parameter's type),
description, an optional inclusive range for numbers, and read-only for values read once at
start-up (a change at run time is then refused by rclpy, not silently ignored)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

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


def declare_parameters(node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node``; returns their values (defaults or overrides) by name."""
    for p in params:
        node.declare_parameter(p.name, p.default, p.descriptor())
    return {p.name: node.get_parameter(p.name).value for p in params}
