"""Bags with known contents for the analysis tests: a move with a chosen deflection history."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flm_common import contract
from flm_common.bag.mcap_writer import McapBagWriter
from flm_common.bag.topics import bag_qos_profile, mcap_topic, typestore

STORE = typestore()
T = STORE.types
#: the synthetic messages' time 0 on the wall clock [ns] (2027-01-15): a message at k = 0 is
#: never at ROS's unset time 0, which no flm bag holds (bag_readers.read_by_others)
EPOCH_NS = 1_800_000_000 * 10**9


def _header(ns: int, frame: str = ""):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
        sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)


def range_msg(ns: int, frame: str, value: float) -> bytes:
    msg = T["sensor_msgs/msg/Range"](header=_header(ns, frame), radiation_type=1,
                                     field_of_view=0.002, min_range=0.05, max_range=0.15,
                                     range=np.float32(value), variance=0.0)
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/Range"))


def trigger_msg(ns: int, rising: bool) -> bytes:
    stamp = _header(ns).stamp
    msg = T["sensor_msgs/msg/TimeReference"](header=_header(ns), time_ref=stamp,
                                             source="rising" if rising else "falling")
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/TimeReference"))


def joint_msg(ns: int, angle: float) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](header=_header(ns), name=["hub_joint"],
                                          position=np.array([angle]),
                                          velocity=np.array([0.0]), effort=np.array([0.0]))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def write_run(path: Path, *, peak: float = 0.004, residual: float = 0.002, freq: float = 5.0,
              zeta: float = 0.02, move_s: float = 1.0, duration_s: float = 5.0,
              rate_tip: float = 1000.0, rate_mid: float = 1000.0,
              edges: list[tuple[float, bool]] | None = None, skip: tuple[str, ...] = (),
              best_effort: bool = False, start_s: float = 100.0, namespace: str = "",
              burst_s: float = 0.0) -> None:
    """A move at t = 1 s (relative to the bag's start): tip deflection ``peak`` sin(pi t / T)
    during it, then ``residual`` e^(-zeta w t) sin(w t); mid-link half of that. ``burst_s``:
    the lasers received in bursts that long, as a DAQ's arrive (their stamps stay on the
    1 kHz grid)."""
    t_move = 1.0
    edges = edges if edges is not None else [(t_move, True), (t_move + move_s, False)]
    w = 2 * math.pi * freq

    def deflection(t: float) -> float:
        s = t - t_move
        if s < 0:
            return 0.0
        if s <= move_s:
            return peak * math.sin(math.pi * s / move_s)
        a = s - move_s
        wd = w * math.sqrt(1 - zeta**2)
        return residual * math.exp(-zeta * w * a) * math.sin(wd * a)

    specs = [contract.TOPIC_LASER_TIP, contract.TOPIC_LASER_MID, contract.TOPIC_TRIGGER,
             contract.TOPIC_JOINT_STATES, contract.TOPIC_HUB_REFERENCE]
    specs = [s for s in specs if s.name not in skip]
    topics = []
    for s in specs:
        topic = mcap_topic(s)
        qos = topic.qos
        if best_effort:  # as `ros2 bag record` of a best-effort publisher writes it
            qos = [bag_qos_profile(s) | {"reliability": "best_effort", "depth": 0}]
        if best_effort or namespace:  # `ros2 bag record` stores absolute names
            name = f"/{namespace}/{topic.name}" if namespace else topic.name
            topic = type(topic)(name, topic.msgtype, topic.msgdef, topic.type_hash, qos)
        topics.append(topic)
    index = {t.name.removeprefix(f"/{namespace}/") if namespace else t.name: i
             for i, t in enumerate(topics)}
    base = round(start_s * 1e9)
    items = []
    for name, rate, frame, scale in (("laser/tip", rate_tip, "laser_tip", 1.0),
                                     ("laser/mid", rate_mid, "laser_mid", 0.5)):
        if name not in index:
            continue
        for k in range(int(duration_s * rate)):
            t = k / rate
            ns = base + round(t * 1e9)
            received = base + round(math.ceil(t / burst_s) * burst_s * 1e9) if burst_s else ns
            items.append((received, index[name],
                          range_msg(ns, frame, 0.1 + scale * deflection(t))))
    if "trigger" in index:
        for t, rising in edges:
            ns = base + round(t * 1e9)
            items.append((ns, index["trigger"], trigger_msg(ns, rising)))
    if "joint_states" in index:
        for k in range(int(duration_s * 250)):
            t = k / 250
            s = min(max((t - t_move) / move_s, 0.0), 1.0)
            angle = math.pi / 4 * s**3 * (10 - 15 * s + 6 * s * s)
            ns = base + round(t * 1e9)
            items.append((ns, index["joint_states"], joint_msg(ns, angle)))
            if 0.0 <= t - t_move <= move_s and "hub/reference" in index:
                items.append((ns, index["hub/reference"], joint_msg(ns, angle)))
    items.sort(key=lambda i: i[0])
    with McapBagWriter(path, topics, custom_data={"run.notes": "synthetic"}) as bag:
        bag.write_many(items)
