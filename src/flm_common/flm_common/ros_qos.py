"""rclpy QoS profiles for the contract's plain QosSpec (the node side of flm_common.contract)."""

from __future__ import annotations

import importlib

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flm_common.contract import QosSpec, TopicSpec

__all__ = ["message_class", "qos_profile"]


def qos_profile(spec: QosSpec | TopicSpec) -> QoSProfile:
    qos = spec.qos if isinstance(spec, TopicSpec) else spec
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                    else DurabilityPolicy.VOLATILE),
    )


def message_class(msgtype: str) -> type:
    """The rclpy message class of a type name (``sensor_msgs/msg/Range``): what a raw
    subscription or a publisher of recorded bytes is created with."""
    package, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{package}.msg"), name)
    return cls
