"""The bulk MCAP writer's bags read back, message for message, with rosbags."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from flm_common.bag import mcap_writer as mcap_bag
from flm_common.bag.mcap_writer import BagTopic, McapBagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
QOS = [{"history": "keep_last", "depth": 10, "reliability": "reliable",
        "durability": "volatile", "deadline": {"sec": 0, "nsec": 0},
        "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "automatic",
        "liveliness_lease_duration": {"sec": 0, "nsec": 0},
        "avoid_ros_namespace_conventions": False}]


def topic(name: str, msgtype: str) -> BagTopic:
    msgdef, _ = STORE.generate_msgdef(msgtype, ros_version=2)
    return BagTopic(name, msgtype, msgdef, STORE.hash_rihs01(msgtype), QOS)


def bool_bytes(value: bool) -> bytes:
    msg = STORE.types["std_msgs/msg/Bool"](data=value)
    return bytes(STORE.serialize_cdr(msg, "std_msgs/msg/Bool"))


def float_bytes(value: float) -> bytes:
    msg = STORE.types["std_msgs/msg/Float64"](data=value)
    return bytes(STORE.serialize_cdr(msg, "std_msgs/msg/Float64"))


def read(path: Path) -> list[tuple[str, int, object]]:
    with AnyReader([path]) as reader:
        return [(c.topic, ts, reader.deserialize(raw, c.msgtype).data)
                for c, ts, raw in reader.messages()]


@pytest.mark.parametrize("chunk_bytes", [1 << 20, 100, 1])
def test_messages_read_back_in_order_across_chunks(tmp_path: Path, chunk_bytes: int,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mcap_bag, "CHUNK_BYTES", chunk_bytes)
    topics = [topic("flag", "std_msgs/msg/Bool"), topic("ns/value", "std_msgs/msg/Float64")]
    expected = []
    with McapBagWriter(tmp_path / "bag", topics) as bag:
        for batch in range(3):
            items = []
            for i in range(10):
                ts = 1_000_000 * (10 * batch + i) + 5
                if i % 3 == 0:
                    items.append((ts, 0, bool_bytes(i % 2 == 0)))
                    expected.append(("flag", ts, i % 2 == 0))
                items.append((ts, 1, float_bytes(0.5 * i)))
                expected.append(("ns/value", ts, 0.5 * i))
            bag.write_many(items)
    assert sorted(read(tmp_path / "bag"), key=lambda m: (m[1], m[0])) == \
        sorted(expected, key=lambda m: (m[1], m[0]))
    with Reader(tmp_path / "bag") as reader:
        assert reader.message_count == len(expected)
        assert reader.start_time == 5 and reader.end_time == 29_000_005 + 1
        assert {c.topic: c.msgcount for c in reader.connections} == {"flag": 12, "ns/value": 30}
        assert {c.topic: c.ext.offered_qos_profiles[0].depth for c in reader.connections} == \
            {"flag": 10, "ns/value": 10}


def test_an_exception_inside_still_leaves_a_readable_bag(tmp_path: Path) -> None:
    def fail() -> None:
        with McapBagWriter(tmp_path / "bag", [topic("flag", "std_msgs/msg/Bool")]) as bag:
            bag.write_many([(1, 0, bool_bytes(True)), (2, 0, bool_bytes(False))])
            raise RuntimeError("the run failed")

    with pytest.raises(RuntimeError):
        fail()
    assert [m[2] for m in read(tmp_path / "bag")] == [True, False]


def test_an_empty_bag_is_valid(tmp_path: Path) -> None:
    with McapBagWriter(tmp_path / "bag", [topic("flag", "std_msgs/msg/Bool")]):
        pass
    with Reader(tmp_path / "bag") as reader:
        assert reader.message_count == 0
        assert [c.topic for c in reader.connections] == ["flag"]


def test_an_existing_bag_is_never_overwritten(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    with pytest.raises(FileExistsError):
        McapBagWriter(tmp_path / "bag", [topic("flag", "std_msgs/msg/Bool")])


def test_writing_after_close_is_refused(tmp_path: Path) -> None:
    bag = McapBagWriter(tmp_path / "bag", [topic("flag", "std_msgs/msg/Bool")])
    bag.close()
    with pytest.raises(ValueError, match="closed"):
        bag.write_many([(1, 0, bool_bytes(True))])


def test_flush_writes_a_chunk_only_once_it_is_old_enough(tmp_path: Path) -> None:
    """The recorder flushes every flush_s: on a simulated clock, a chunk younger than the age
    asked for stays pending, an older one is written (and readable by a scan of the file)."""
    from flm_common.clock import SimulatedClock

    clock = SimulatedClock()
    bag = McapBagWriter(tmp_path / "bag", [topic("flag", "std_msgs/msg/Bool")], clock=clock)
    bag.write_many([(1, 0, bool_bytes(True))])
    size = (tmp_path / "bag" / "bag.mcap").stat().st_size
    clock.advance(0.4)
    bag.flush(max_age_s=0.5)
    assert (tmp_path / "bag" / "bag.mcap").stat().st_size == size  # not yet
    clock.advance(0.1)
    bag.flush(max_age_s=0.5)
    assert (tmp_path / "bag" / "bag.mcap").stat().st_size > size  # the chunk went out
    bag.close()
    assert [(t, ts) for t, ts, _ in read(tmp_path / "bag")] == [("flag", 1)]
