"""rclpy QoS profiles for the contract's plain QosSpec (the node side of flm_common.contract)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flm_common.contract import QosSpec, TopicSpec

__all__ = ["qos_profile"]


def qos_profile(spec: QosSpec | TopicSpec) -> QoSProfile:
    qos = spec.qos if isinstance(spec, TopicSpec) else spec
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local
                    else DurabilityPolicy.VOLATILE),
    )
