"""Every flm node's /diagnostics report, built in one place, and the one publish that tolerates
rclpy shutting down under a node's thread."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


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
