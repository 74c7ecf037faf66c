"""rosbag2 metadata of the contract's topics, for every bag flm writes: each topic's message
definition, type hash and offered QoS as rosbags and rosbag2 spell them. rosbags' Jazzy
typestore holds the definitions (common_interfaces only)."""

from __future__ import annotations

from functools import cache
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_typestore

from flm_common import contract
from flm_common.bag.mcap_parts import BagTopic

__all__ = ["bag_qos", "bag_qos_profile", "mcap_topic", "typestore"]

_INFINITE = {"sec": 2147483647, "nsec": 4294967295}


@cache
def typestore() -> Any:
    """rosbags' typestore of ROS 2 Jazzy (common_interfaces)."""
    return get_typestore(Stores.ROS2_JAZZY)


def bag_qos(spec: contract.TopicSpec) -> Qos:
    """The contract's QoS as rosbags records an offered profile."""
    zero = QosTime(0, 0)
    infinite = QosTime(_INFINITE["sec"], _INFINITE["nsec"])
    return Qos(QosHistory.KEEP_LAST, spec.qos.depth,
               QosReliability.RELIABLE if spec.qos.reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if spec.qos.transient_local
               else QosDurability.VOLATILE, infinite, infinite, QosLiveliness.AUTOMATIC, zero,
               False)


def bag_qos_profile(spec: contract.TopicSpec) -> dict[str, Any]:
    """The same profile as rosbag2's metadata (version 9) spells it."""
    return {"history": "keep_last", "depth": spec.qos.depth,
            "reliability": "reliable" if spec.qos.reliable else "best_effort",
            "durability": "transient_local" if spec.qos.transient_local else "volatile",
            "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE),
            "liveliness": "automatic", "liveliness_lease_duration": {"sec": 0, "nsec": 0},
            "avoid_ros_namespace_conventions": False}


@cache
def mcap_topic(spec: contract.TopicSpec, name: str | None = None) -> BagTopic:
    """The bag topic of ``spec`` stored as ``name`` (its fully qualified name; default the
    contract's)."""
    store = typestore()
    msgdef, _ = store.generate_msgdef(spec.msg_type, ros_version=2)
    return BagTopic(name or spec.name, spec.msg_type, msgdef, store.hash_rihs01(spec.msg_type),
                    [bag_qos_profile(spec)])
