"""A node's parameters as one table: the node declares them from it (with descriptors), the
YAML config and the docs list them from it, and plain code checks values against it. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from flm_common.errors import ParameterError

__all__ = ["Param", "ParameterError", "check_values", "parameters_markdown"]


@dataclass(frozen=True)
class Param:
    """One parameter: name, default, description, range or choices, whether it may change at run
    time. A tuple default makes it a list of numbers (a ROS double array), each in the range."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True
    choices: tuple[str, ...] = ()

    @property
    def file_default(self) -> Any:
        """The default as a parameter file (YAML) writes it: a list for a list parameter."""
        return list(self.default) if isinstance(self.default, tuple) else self.default


def check_values(params: Sequence[Param], values: Mapping[str, Any], what: str,
                 error: type[Exception] = ParameterError) -> dict[str, Any]:
    """Defaults filled in, types, ranges and choices checked; raises ``error`` naming the
    parameter (``what`` says whose parameters they are)."""
    names = {p.name for p in params}
    unknown = set(values) - names
    if unknown:
        raise error(f"unknown {what} parameter(s): {sorted(unknown)}")
    out = {p.name: values.get(p.name, p.default) for p in params}
    for p in params:
        value = out[p.name]
        if p.choices and value not in p.choices:
            raise error(f"{p.name} must be one of {list(p.choices)}, got {value!r}")
        if isinstance(p.default, bool):
            if not isinstance(value, bool):
                raise error(f"{p.name} must be true or false, got {value!r}")
            continue
        if isinstance(p.default, str):
            if not isinstance(value, str):
                raise error(f"{p.name} must be a string, got {value!r}")
            continue
        if isinstance(p.default, tuple):
            out[p.name] = _numbers(p, value, error)
            continue
        if p.low is None or p.high is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise error(f"{p.name} must be a number, got {value!r}")
        if isinstance(p.default, int) and not float(value).is_integer():
            raise error(f"{p.name} must be an integer, got {value!r}")
        if not (math.isfinite(value) and p.low <= value <= p.high):
            raise error(f"{p.name} must be from {p.low:g} to {p.high:g}, got {value!r}")
    return out


def _numbers(p: Param, value: Any, error: type[Exception]) -> tuple[float, ...]:
    """A list parameter's value as a tuple of floats, each checked against the range."""
    if value is None:  # declared without a value (rclpy's NOT_SET): the empty list
        return ()
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise error(f"{p.name} must be a list of numbers, got {value!r}")
    items = list(value)
    for item in items:
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise error(f"{p.name} must be a list of numbers, got {value!r}")
        if p.low is not None and p.high is not None and \
                not (math.isfinite(item) and p.low <= item <= p.high):
            raise error(f"{p.name} items must be from {p.low:g} to {p.high:g}, got {item!r}")
    return tuple(float(item) for item in items)


def parameters_markdown(params: Sequence[Param]) -> str:
    """The docs' table of a node's parameters (its page in docs/)."""
    lines = ["| parameter | default | range | meaning |", "|---|---|---|---|"]
    for p in params:
        if p.choices:
            rng = ", ".join(p.choices)
        else:
            rng = f"{p.low:g} .. {p.high:g}" if p.low is not None else ""
        ro = "" if p.read_only else " (settable at run time)"
        lines.append(f"| `{p.name}` | `{p.file_default!r}` | {rng} | {p.description}{ro} |")
    return "\n".join(lines) + "\n"
