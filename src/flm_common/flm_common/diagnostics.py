"""Every flm node's /diagnostics report, built in one place, and the one publish that tolerates
rclpy shutting down under a node's thread."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node

from flm_common.health import ERROR, OK, WARN, Status

__all__ = ["ERROR", "OK", "WARN", "publish_guarded", "publish_status", "report"]


def report(node: Node, what: str, hardware_id: str, level: Any, message: str,
           values: Mapping[str, object]) -> DiagnosticArray:
    """One status, named ``<node>: <what>``, stamped now by the node's clock; the values as
    text in their order."""
    status = DiagnosticStatus(name=f"{node.get_name()}: {what}", hardware_id=hardware_id,
                              level=level, message=message,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def publish_status(node: Node, publisher: Any, what: str, hardware_id: str,
                   status: Status) -> None:
    """A core's :class:`~flm_common.health.Status` as the node's report, published guarded."""
    publish_guarded(node, publisher, report(node, what, hardware_id, status.level,
                                            status.message, status.values))


def publish_guarded(node: Node, publisher: Any, *messages: Any) -> None:
    """Publish unless rclpy is shutting down: a node's own thread (a control loop, an
    acquisition) may publish while Ctrl-C takes the context down, and that publish is dropped;
    any other failure is raised."""
    if not node.context.ok():
        return
    try:
        for msg in messages:
            publisher.publish(msg)
    except RCLError:
        if node.context.ok():
            raise
