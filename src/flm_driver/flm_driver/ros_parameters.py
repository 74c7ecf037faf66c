"""Declaring a node's parameter table (flm_driver.parameter_table) with descriptors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from flm_driver.parameter_table import Param


def declare_parameters(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare every parameter once, with its description, range and read-only flag; return
    the values the node was started with."""
    values = {}
    for p in params:
        description = p.description
        if p.choices:
            description += f" (one of: {', '.join(p.choices)})"
        descriptor = ParameterDescriptor(description=description, read_only=p.read_only)
        if p.low is not None and isinstance(p.default, float):
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                                  to_value=float(p.high))]
        elif p.low is not None and isinstance(p.default, int) and not isinstance(p.default,
                                                                                  bool):
            descriptor.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                                     step=1)]
        values[p.name] = node.declare_parameter(p.name, p.default, descriptor).value
    return values
