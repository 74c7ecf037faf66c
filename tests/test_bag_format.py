"""flm's bags against rosbag2's format, not against flm's reader.

The reference is a bag that rosbags' own Writer makes (rosbags implements rosbag2's storage
formats; rosbag2_storage_mcap's record layout is documented in rosbag2's
``rosbag2_storage_mcap/README.md`` and the MCAP specification) holding the same topics, QoS,
custom data and messages as an flm bag of the twin (``flm simulate --bag``'s writer). The two
must agree in structure: metadata.yaml's keys and types, the in-file ``rosbag2`` metadata record
(the bare BagMetadata mapping that ``ros2 bag play`` / ``ros2 bag info FILE.mcap`` decode),
schemas, channel metadata (``offered_qos_profiles``; flm also writes rosbag2's
``topic_type_hash``) and the message encoding. The files are read with the ``mcap`` package's
reader, which is neither flm's nor rosbags'."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from flm_common.bag.topics import bag_qos, typestore
from flm_sim.twin.bag import bag_topics, write_scenario

sys.path.insert(0, str(Path(__file__).parent))
from bag_readers import read_by_others

CUSTOM = {"run.notes": "format test"}


def shape(value: Any) -> Any:
    """A value's structure: mappings by key, lists by their first item, scalars by type."""
    if isinstance(value, dict):
        return {k: shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return [shape(value[0])] if value else []
    return type(value).__name__


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """flm's bags of 0.3 s of the twin in /flm, and rosbags' of the same messages."""
    folder = tmp_path_factory.mktemp("bags")
    out = {}
    for storage in ("mcap", "sqlite3"):
        flm = folder / f"flm_{storage}"
        write_scenario(flm, {"cable_pairs": 1}, 0.3, 0.1, storage, custom_data=CUSTOM)
        out[f"flm_{storage}"] = flm
        reference = folder / f"rosbags_{storage}"
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Reader(flm) as reader, Writer(reference, version=Writer.VERSION_LATEST,
                                           storage_plugin=plugin) as writer:
            custom = yaml.safe_load((flm / "metadata.yaml").read_text())[
                "rosbag2_bagfile_information"]["custom_data"]
            for key, value in custom.items():
                writer.set_custom_data(key, value)
            specs = {f"/flm/{s.name}" if not s.name.startswith("/") else s.name: s
                     for s in bag_topics()}
            connections = {c.topic: writer.add_connection(
                c.topic, c.msgtype, typestore=typestore(),
                offered_qos_profiles=[bag_qos(specs[c.topic])]) for c in reader.connections}
            for connection, ts, data in reader.messages():
                writer.write(connections[connection.topic], ts, data)
        out[f"rosbags_{storage}"] = reference
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_metadata_yaml_has_rosbags_keys_and_types(bags, storage):
    ours = yaml.safe_load((bags[f"flm_{storage}"] / "metadata.yaml").read_text())
    theirs = yaml.safe_load((bags[f"rosbags_{storage}"] / "metadata.yaml").read_text())
    assert shape(ours) == shape(theirs)
    info, ref = ours["rosbag2_bagfile_information"], theirs["rosbag2_bagfile_information"]
    for key in ("version", "storage_identifier", "message_count", "starting_time", "duration",
                "compression_format", "compression_mode", "custom_data"):
        assert info[key] == ref[key], key
    assert sorted(info["topics_with_message_count"], key=lambda t: t["topic_metadata"]["name"]) \
        == sorted(ref["topics_with_message_count"], key=lambda t: t["topic_metadata"]["name"])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_topics_are_stored_fully_qualified(bags, storage):
    with Reader(bags[f"flm_{storage}"]) as reader:
        topics = {c.topic for c in reader.connections}
    assert "/flm/laser/tip" in topics and "/flm/joint_states" in topics
    assert all(t.startswith("/") for t in topics)


def mcap_file(bag: Path) -> Path:
    (file,) = bag.glob("*.mcap")
    return file


def records(bag: Path) -> dict[str, Any]:
    with mcap_file(bag).open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        messages = [(channel.topic, message.log_time, message.data)
                    for _, channel, message in reader.iter_messages(log_time_order=False)]
    return {"summary": summary, "metadata": metadata, "messages": messages,
            "header": None}


def test_the_in_file_rosbag2_record_is_the_bare_bag_metadata(bags):
    ours = records(bags["flm_mcap"])["metadata"]["rosbag2"]
    theirs = records(bags["rosbags_mcap"])["metadata"]["rosbag2"]
    assert set(ours) == set(theirs) == {"serialized_metadata"}
    mine = yaml.safe_load(ours["serialized_metadata"])
    ref = yaml.safe_load(theirs["serialized_metadata"])
    assert "rosbag2_bagfile_information" not in mine
    assert mine["version"] == ref["version"] and mine["storage_identifier"] == "mcap"
    assert shape(mine) == shape(ref)
    assert mine["topics_with_message_count"] == yaml.safe_load(
        (bags["flm_mcap"] / "metadata.yaml").read_text()
    )["rosbag2_bagfile_information"]["topics_with_message_count"]


def test_schemas_channels_and_messages_match_rosbags(bags):
    ours, theirs = records(bags["flm_mcap"]), records(bags["rosbags_mcap"])
    schemas = {s.name: (s.encoding, s.data) for s in ours["summary"].schemas.values()}
    ref_schemas = {s.name: (s.encoding, s.data) for s in theirs["summary"].schemas.values()}
    assert schemas == ref_schemas
    channels = {c.topic: c for c in ours["summary"].channels.values()}
    ref_channels = {c.topic: c for c in theirs["summary"].channels.values()}
    assert set(channels) == set(ref_channels)
    with Reader(bags["rosbags_mcap"]) as reader:
        digests = {c.topic: c.digest for c in reader.connections}
    for topic, channel in channels.items():
        ref = ref_channels[topic]
        assert channel.message_encoding == ref.message_encoding == "cdr"
        assert ours["summary"].schemas[channel.schema_id].name == \
            theirs["summary"].schemas[ref.schema_id].name
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == \
            yaml.safe_load(ref.metadata["offered_qos_profiles"])
        # rosbag2 (Jazzy) also writes the type hash; rosbags' reader computes the same one
        assert channel.metadata["topic_type_hash"] == digests[topic]
    assert sorted(ours["messages"]) == sorted(theirs["messages"])
    stats, ref_stats = ours["summary"].statistics, theirs["summary"].statistics
    assert (stats.message_count, stats.message_start_time, stats.message_end_time) == \
        (ref_stats.message_count, ref_stats.message_start_time, ref_stats.message_end_time)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_every_reader_sees_every_message(bags, storage):
    counts = read_by_others(bags[f"flm_{storage}"])
    assert counts == read_by_others(bags[f"rosbags_{storage}"])
    assert counts["/flm/laser/tip"] > 250  # 0.3 s at 1 kHz, less the lasers' lag
