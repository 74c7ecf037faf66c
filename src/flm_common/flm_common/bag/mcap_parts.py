"""What flm's MCAP writer (flm_common.bag.mcap_writer) and its reader of a cut file
(flm_common.bag.mcap_resume) share: the custom-data record's name, a topic of the bag, a chunk
being built, what a resume found. Below both, so that neither imports the other. No rclpy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["CUSTOM_METADATA", "BagTopic", "Chunk", "Resumed"]

#: name of the MCAP metadata record holding custom_data at the start of the file
CUSTOM_METADATA = "flm"

@dataclass(frozen=True)
class BagTopic:
    """One topic of the bag; ``qos`` is the list of offered QoS profiles as rosbag2 writes it."""

    name: str
    msgtype: str  # e.g. sensor_msgs/msg/Range
    msgdef: str  # the ros2msg definition with its dependencies
    type_hash: str  # RIHS01_...
    qos: list[dict[str, Any]]


@dataclass(frozen=True)
class Resumed:
    """What :meth:`McapBagWriter.resume` found: the messages kept, the bytes cut off the end
    (a record half written), the chunks left out (CRC mismatch), whether the file was whole."""

    messages: int
    cut_bytes: int
    corrupt_chunks: int
    was_whole: bool


@dataclass
class Chunk:
    """A chunk being built: its records, size, time span and message index."""

    parts: list[bytes] = field(default_factory=list)
    size: int = 0
    start: int = 0
    end: int = 0
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
