"""A node's health as its pure core states it: a level (diagnostic_msgs/DiagnosticStatus's
byte values, so that flm_common.diagnostics sends them unchanged), a message and named values.
No rclpy: supervisors and cores build a :class:`Status`, the node publishes it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

__all__ = ["ERROR", "OK", "STALE", "WARN", "Status"]

OK: Final = b"\x00"
WARN: Final = b"\x01"
ERROR: Final = b"\x02"
STALE: Final = b"\x03"


@dataclass(frozen=True)
class Status:
    """A core's health for /diagnostics: level, message and key-value figures."""

    level: bytes
    message: str
    values: dict[str, object] = field(default_factory=dict)
