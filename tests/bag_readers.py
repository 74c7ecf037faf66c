"""Reading an flm bag with other people's readers: rosbags (what rosbag2's format says, in
Python) and the ``mcap`` package (the MCAP project's own reader, which knows nothing of flm or
rosbags). A test that writes a bag calls :func:`read_by_others` on it, which also holds that no
message is stamped or logged at 0, ROS's unset time."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def mcap_counts(file: Path) -> Counter[str]:
    """Messages per topic, by the mcap package's reader (summary and chunks)."""
    with file.open("rb") as stream:
        reader = make_reader(stream)
        return Counter(channel.topic for _, channel, _ in reader.iter_messages())


def rosbags_counts(bag: Path, refused: dict[str, str] | None = None) -> Counter[str]:
    """Messages per topic, by rosbags' reader; ``refused``: filled with the topics whose
    messages rosbags' CDR deserializer (Jazzy's definitions) refuses, one message each saying
    why, of :data:`DECODED_PER_TOPIC` spread over each topic and its last."""
    store = get_typestore(Stores.ROS2_JAZZY)
    counts: Counter[str] = Counter()
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            k = counts[connection.topic]
            counts[connection.topic] += 1
            if refused is None or connection.topic in refused:
                continue
            every = max(1, connection.msgcount // DECODED_PER_TOPIC)
            if k % every == 0 or k == connection.msgcount - 1:
                try:
                    store.deserialize_cdr(raw, connection.msgtype)
                except Exception as exc:  # rosbags' SerdeError, or a struct/index error
                    refused[connection.topic] = f"message {k} ({len(raw)} bytes): {exc}"
        # rosbags' message counts come from metadata.yaml: they must be the data's
        assert {c.topic: c.msgcount for c in reader.connections if c.msgcount} == dict(counts)
    return counts


#: the contract's types whose first field is a std_msgs/Header stamped with a time: its stamp
#: is the CDR's bytes 4-11 (after the 4-byte encapsulation header: sec int32, nanosec uint32).
#: Not trajectory_msgs/JointTrajectory (the command topic): its header stamp 0 means "start
#: now" (trajectory_msgs' own definition), which is what flm move sends.
HEADER_FIRST = {"sensor_msgs/msg/Range", "sensor_msgs/msg/JointState",
                "sensor_msgs/msg/TimeReference", "visualization_msgs/msg/Marker",
                "diagnostic_msgs/msg/DiagnosticArray"}


def unset_times(bag: Path) -> list[str]:
    """Every message logged at 0 or whose header is stamped 0 (ROS's unset time), as
    ``topic: what`` (rosbags' raw reader: no flm code)."""
    found = []
    with Reader(bag) as reader:
        for connection, log_time, raw in reader.messages():
            if log_time == 0:
                found.append(f"{connection.topic}: log time 0")
            if connection.msgtype in HEADER_FIRST and not any(bytes(raw[4:12])):
                found.append(f"{connection.topic}: header stamp 0 (log time {log_time})")
    return found


#: messages of a topic rosbags decodes (evenly spread, the last included). A setpoint stream
#: serialized by rclpy's serialize_message, its buffer 4 bytes too long, was counted but never
#: decoded here, and rosbags refused every one.
DECODED_PER_TOPIC = 200


def read_by_others(bag: Path) -> Counter[str]:
    """The bag's messages per topic; rosbags and (for MCAP) the mcap package must agree,
    rosbags decodes them, and no message is logged or stamped at 0."""
    refused: dict[str, str] = {}
    counts = rosbags_counts(bag, refused)
    assert not refused, f"{bag}: rosbags cannot decode: {refused}"
    for file in sorted(Path(bag).glob("*.mcap")):
        assert mcap_counts(file) == counts, file
    unset = unset_times(bag)
    assert not unset, f"{bag}: {len(unset)} messages at ROS's unset time 0: {unset[:5]}"
    return counts
