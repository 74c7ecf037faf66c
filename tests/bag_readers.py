"""Reading an flm bag with other people's readers: rosbags (what rosbag2's format says, in
Python) and the ``mcap`` package (the MCAP project's own reader, which knows nothing of flm or
rosbags). A test that writes a bag calls :func:`read_by_others` on it."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from rosbags.rosbag2 import Reader


def mcap_counts(file: Path) -> Counter[str]:
    """Messages per topic, by the mcap package's reader (summary and chunks)."""
    with file.open("rb") as stream:
        reader = make_reader(stream)
        return Counter(channel.topic for _, channel, _ in reader.iter_messages())


def rosbags_counts(bag: Path) -> Counter[str]:
    counts: Counter[str] = Counter()
    with Reader(bag) as reader:
        for connection, _, _ in reader.messages():
            counts[connection.topic] += 1
        # rosbags' message counts come from metadata.yaml: they must be the data's
        assert {c.topic: c.msgcount for c in reader.connections if c.msgcount} == dict(counts)
    return counts


def read_by_others(bag: Path) -> Counter[str]:
    """The bag's messages per topic; rosbags and (for MCAP) the mcap package must agree."""
    counts = rosbags_counts(bag)
    for file in sorted(Path(bag).glob("*.mcap")):
        assert mcap_counts(file) == counts, file
    return counts
