"""rclpy QoS profiles for the contract's plain QosSpec (the node side of flm_common.contract)."""

from __future__ import annotations

import importlib

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flm_common.contract import QosSpec, TopicSpec

__all__ = ["READER_HISTORY", "message_class", "qos_profile", "reader_qos"]

#: unread messages a reader that must lose nothing keeps (the recorder, ``flm view``): 10 s of
#: the rig's fastest (1 kHz) topics
READER_HISTORY = 10_000


def qos_profile(spec: QosSpec | TopicSpec) -> QoSProfile:
    """The rclpy QoSProfile of a contract topic (or of a QoS spec)."""
    qos = spec.qos if isinstance(spec, TopicSpec) else spec
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                    else DurabilityPolicy.VOLATILE),
    )


def reader_qos(spec: TopicSpec) -> QoSProfile:
    """The contract's QoS for ``spec`` with a history ``READER_HISTORY`` deep (depth does not
    enter QoS matching): a reader held up for over a second (a starved core, a flush on a
    loaded disk) lost the unread messages beyond the contract's 1,000 (585 of 3,000 seen)."""
    qos = qos_profile(spec)
    qos.depth = max(qos.depth, READER_HISTORY)
    return qos


def message_class(msgtype: str) -> type:
    """The rclpy message class of a type name (``sensor_msgs/msg/Range``): what a raw
    subscription or a publisher of recorded bytes is created with."""
    package, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{package}.msg"), name)
    return cls
