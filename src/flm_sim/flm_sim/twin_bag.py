"""`flm simulate --bag`: the twin's scenario written straight to a rosbag2 bag, faster than real
time, with exactly the messages the live node publishes (same core, same message builders,
serialized by rclpy), stamped on the simulation clock from 0."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_typestore

from flm_driver import contract
from flm_sim.twin_core import TwinEngine
from flm_sim.twin_messages import chunk_messages, initial_messages
from flm_sim.twin_parameters import twin_config, twin_settings

STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
#: DAQ steps per advance: larger than the live node's, which gives the same run
BAG_CHUNK_STEPS = 200


def bag_qos(spec: contract.TopicSpec) -> Qos:
    """The contract's QoS as rosbag2 records an offered profile."""
    zero = QosTime(0, 0)
    infinite = QosTime(2147483647, 4294967295)
    return Qos(QosHistory.KEEP_LAST, spec.qos.depth,
               QosReliability.RELIABLE if spec.qos.reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if spec.qos.transient_local
               else QosDurability.VOLATILE, infinite, infinite, QosLiveliness.AUTOMATIC, zero,
               False)


def bag_topics() -> list[contract.TopicSpec]:
    """What the bag holds: everything the live twin publishes but /diagnostics (about the
    process, not the rig) and /clock."""
    skip = {contract.TOPIC_DIAGNOSTICS.name, contract.TOPIC_CLOCK.name,
            contract.TOPIC_HUB_TRAJECTORY.name}
    return [t for t in contract.TOPICS if t.name not in skip]


def write_scenario(path: Path, values: Mapping[str, Any], t_end: float, move_at: float,
                   storage: str = "mcap") -> dict[str, Any]:
    """Run the twin from rest, command the move of ``move.*`` at ``move_at`` [s] (negative:
    none) and record until ``t_end`` [s]. Returns the message count of each topic
    (``messages``), the wall time and the real-time factor."""
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"the bag's duration must be > 0 s, got {t_end}")
    config = twin_config(values)
    engine = TwinEngine(config, twin_settings(values, config))
    target = math.radians(float(values.get("move.target_deg", 45.0)))
    duration = float(values.get("move.duration_s", 1.0))
    typestore = get_typestore(Stores.ROS2_JAZZY)
    wall = time.perf_counter()
    counts: dict[str, int] = {}
    with Writer(path, version=Writer.VERSION_LATEST, storage_plugin=STORAGE[storage]) as writer:
        connections = {spec.name: writer.add_connection(
            spec.name, spec.msg_type, typestore=typestore, offered_qos_profiles=[bag_qos(spec)])
            for spec in bag_topics()}

        def write(items: list) -> None:
            for t, topic, msg in items:
                writer.write(connections[topic], round(t * 1e9), serialize_message(msg))
                counts[topic] = counts.get(topic, 0) + 1

        write(initial_messages())
        steps_total = math.floor(t_end / engine.dt + 1e-9)
        move_step = round(move_at / engine.dt) if move_at >= 0.0 else -1
        while engine.step < steps_total:
            if engine.step == move_step:
                engine.command_move(target, duration)
            stop = steps_total if move_step <= engine.step else move_step
            n = min(BAG_CHUNK_STEPS, stop - engine.step)
            write(chunk_messages(engine.advance(n), 0, engine.model.cable_names))
    wall = time.perf_counter() - wall
    return {"messages": counts, "real_time_factor": t_end / wall, "wall_s": wall}
