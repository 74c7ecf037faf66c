"""A rosbag2 bag (storage ``mcap``, metadata version 9) written in bulk.

rosbags' Writer costs about 12 us per message and some 35 ms of YAML per bag, which is more than
a faster-than-real-time twin run has for all of its thousands of messages. This writer takes
already serialized messages in batches and writes the same file layout rosbags and rosbag2 write:
header, schemas and channels, uncompressed chunks of at most 1 MiB with their message indexes,
then the summary (schemas, channels, chunk indexes, statistics, the rosbag2 metadata record)
and ``metadata.yaml`` beside the ``.mcap`` file. Readers: rosbags, ``ros2 bag``, Foxglove,
PlotJuggler (all use the summary). Pure Python: no rclpy, no rosbags.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable, Sequence
from contextlib import suppress
from itertools import chain
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml

from flm_common.bag.mcap_parts import CUSTOM_METADATA, BagTopic, Chunk, Resumed
from flm_common.bag.mcap_records import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    U16,
    U32,
    U64,
    pack_map,
    pack_string,
)
from flm_common.bag.mcap_records import record as mcap_record
from flm_common.bag.mcap_resume import scan_for_resume
from flm_common.clock import SYSTEM_CLOCK, Clock

__all__ = ["CHUNK_BYTES", "CUSTOM_METADATA", "BagTopic", "McapBagWriter", "Resumed",
           "bagfile_information"]

CHUNK_BYTES = 1 << 20
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish
_MESSAGE_OVERHEAD = _MESSAGE.size - 9  # the record length counts what follows opcode + length


def bagfile_information(storage: str, file_name: str, start: int, duration: int,
                        topics: Sequence[tuple[str, str, list[dict[str, Any]], str, int]],
                        custom_data: dict[str, str] | None) -> dict[str, Any]:
    """metadata.yaml (rosbag2 metadata version 9) of a one-file bag; ``topics``: each one's
    name, type, offered QoS profiles, type hash and message count."""
    total = sum(t[4] for t in topics)
    return {"rosbag2_bagfile_information": {
        "version": 9,
        "storage_identifier": storage,
        "relative_file_paths": [file_name],
        "starting_time": {"nanoseconds_since_epoch": start},
        "duration": {"nanoseconds": duration},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": qos, "type_description_hash": digest},
             "message_count": count}
            for name, msgtype, qos, digest, count in topics],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": total}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": "jazzy",
    }}


def _yaml(value: object) -> str:
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's is 10x faster
    return str(yaml.dump(value, Dumper=dumper, sort_keys=False))


class _CrcFile:
    """The bag's file, with the CRC-32 of every byte written since :meth:`restart`: MCAP's
    data-section CRC (from the magic to the DataEnd record) and summary CRC."""

    def __init__(self, raw: BinaryIO) -> None:
        self.raw = raw
        self.crc = 0

    def write(self, data: bytes) -> int:
        self.crc = zlib.crc32(data, self.crc)
        return self.raw.write(data)

    def restart(self) -> None:
        self.crc = 0

    def tell(self) -> int:
        return self.raw.tell()

    def flush(self) -> None:
        self.raw.flush()

    def fileno(self) -> int:
        return self.raw.fileno()

    def close(self) -> None:
        self.raw.close()


class McapBagWriter:
    """Write a bag directory at ``path`` (which must not exist yet). Use as a context manager:
    leaving it, even by an exception, closes the bag with everything written so far."""

    def __init__(self, path: Path, topics: Sequence[BagTopic], library: str = "flm",
                 custom_data: dict[str, str] | None = None, clock: Clock = SYSTEM_CLOCK) -> None:
        """``custom_data``: rosbag2's custom_data (metadata.yaml), also written as an MCAP
        metadata record named ``flm`` at the start of the file, so that a bag whose writer was
        killed still carries it."""
        self.path = Path(path)
        self.clock = clock  # the age of the pending chunk, for flush(max_age_s)
        self.path.mkdir(parents=True, exist_ok=False)
        self.file_name = f"{self.path.name}.mcap"
        self.topics = list(topics)
        self.custom_data = dict(custom_data or {})
        self._io = _CrcFile((self.path / self.file_name).open("xb"))
        self._io.write(MAGIC)
        self._io.write(mcap_record(OP_HEADER, pack_string("ros2") + pack_string(library)))
        self._schemas = [self._schema_record(i + 1, t) for i, t in enumerate(self.topics)]
        self._channels = [self._channel_record(i + 1, t) for i, t in enumerate(self.topics)]
        self._io.write(b"".join(self._schemas + self._channels))
        self._early_metadata: list[tuple[int, int, str]] = []
        if self.custom_data:
            start = self._io.tell()
            self._io.write(mcap_record(OP_METADATA, pack_string(CUSTOM_METADATA) + pack_map(
                (pack_string(k), pack_string(v)) for k, v in self.custom_data.items())))
            self._early_metadata.append((start, self._io.tell() - start, CUSTOM_METADATA))
        self._chunk_opened = clock.monotonic()
        self._chunk = Chunk()
        self._chunk_indexes: list[bytes] = []
        self.counts = [0] * len(self.topics)
        self.start = 2**63 - 1
        self.end = 0
        self.closed = False

    @staticmethod
    def _schema_record(schema_id: int, topic: BagTopic) -> bytes:
        data = topic.msgdef.encode()
        return mcap_record(OP_SCHEMA, U16.pack(schema_id) + pack_string(topic.msgtype)
                       + pack_string("ros2msg") + U32.pack(len(data)) + data)

    @staticmethod
    def _channel_record(channel_id: int, topic: BagTopic) -> bytes:
        metadata = pack_map([(pack_string("offered_qos_profiles"),
                          pack_string(_yaml(topic.qos))),
                         (pack_string("topic_type_hash"), pack_string(topic.type_hash))])
        return mcap_record(OP_CHANNEL, U16.pack(channel_id) + U16.pack(channel_id)
                       + pack_string(topic.name) + pack_string("cdr") + metadata)

    def write_many(self, messages: Iterable[tuple[int, int, bytes]]) -> None:
        """``messages``: (timestamp [ns], topic index into ``topics``, serialized CDR bytes),
        in time order."""
        if self.closed:
            raise ValueError(f"the bag {self.path} is closed")
        pack = _MESSAGE.pack
        chunk = self._chunk
        parts = chunk.parts
        counts = self.counts
        for ts, index, data in messages:
            if chunk.size >= CHUNK_BYTES:
                self._close_chunk()
                chunk = self._chunk
                parts = chunk.parts
            channel = index + 1
            entries = chunk.index.get(channel)
            if entries is None:
                entries = chunk.index[channel] = []
            entries.append((ts, chunk.size))
            parts.append(pack(OP_MESSAGE, _MESSAGE_OVERHEAD + len(data), channel, 0, ts, ts))
            parts.append(data)
            chunk.size += _MESSAGE.size + len(data)
            counts[index] += 1

    def add_custom_data(self, values: dict[str, str]) -> None:
        """More custom_data, written at once as another ``flm`` metadata record."""
        if self.closed or not values:
            return
        self.custom_data.update(values)
        start = self._io.tell()
        self._io.write(mcap_record(OP_METADATA, pack_string(CUSTOM_METADATA) + pack_map(
            (pack_string(k), pack_string(v)) for k, v in values.items())))
        self._early_metadata.append((start, self._io.tell() - start, CUSTOM_METADATA))

    def flush(self, max_age_s: float = 0.0) -> None:
        """Write the pending chunk if it is older than ``max_age_s`` and push the file to the
        disk: what a killed writer leaves is then readable up to that point."""
        if self.closed or self.clock.monotonic() - self._chunk_opened < max_age_s:
            return
        self._close_chunk()
        self._io.flush()
        os.fsync(self._io.fileno())

    def _close_chunk(self) -> None:
        self._chunk_opened = self.clock.monotonic()
        chunk = self._chunk
        if not chunk.size:
            return
        self._chunk = Chunk()
        chunk.start = min(min(ts for ts, _ in entries) for entries in chunk.index.values())
        chunk.end = max(max(ts for ts, _ in entries) for entries in chunk.index.values())
        records = b"".join(chunk.parts)
        # the records' CRC-32: a reader finds a chunk damaged on the disk
        content = (U64.pack(chunk.start) + U64.pack(chunk.end) + U64.pack(len(records))
                   + U32.pack(zlib.crc32(records)) + pack_string("") + U64.pack(len(records))
                   + records)
        chunk_start = self._io.tell()
        self._io.write(mcap_record(OP_CHUNK, content))
        self._write_indexes(chunk, chunk_start, len(records))

    def _write_indexes(self, chunk: Chunk, chunk_start: int, records_size: int) -> None:
        """The message indexes of the chunk just written (they follow it) and its chunk
        index (kept for the summary)."""
        self.start = min(self.start, chunk.start)
        self.end = max(self.end, chunk.end)
        chunk_end = self._io.tell()
        offsets = []
        indexes = []
        position = chunk_end
        for channel, entries in sorted(chunk.index.items()):
            body = struct.pack(f"<{2 * len(entries)}Q", *chain.from_iterable(entries))
            record = mcap_record(OP_MESSAGE_INDEX, U16.pack(channel) + U32.pack(len(body)) + body)
            offsets.append(U16.pack(channel) + U64.pack(position))
            indexes.append(record)
            position += len(record)
        self._io.write(b"".join(indexes))
        self._chunk_indexes.append(self._chunk_index(chunk, chunk_start, chunk_end,
                                                     b"".join(offsets), position - chunk_end,
                                                     records_size))

    @staticmethod
    def _chunk_index(chunk: Chunk, chunk_start: int, chunk_end: int, offset_map: bytes,
                     indexes_size: int, records_size: int) -> bytes:
        return mcap_record(OP_CHUNK_INDEX, (
            U64.pack(chunk.start) + U64.pack(chunk.end) + U64.pack(chunk_start)
            + U64.pack(chunk_end - chunk_start) + U32.pack(len(offset_map)) + offset_map
            + U64.pack(indexes_size) + pack_string("") + U64.pack(records_size)
            + U64.pack(records_size)))

    @classmethod
    def resume(cls, path: Path, clock: Clock = SYSTEM_CLOCK) -> tuple[McapBagWriter, Resumed]:
        """Open for writing again a bag this writer left unfinished (killed, or stopped by a
        full disk): every whole record is kept, the file is cut after the last one, and the
        writer carries on as if it had never stopped, so that :meth:`close` writes the summary,
        the footer and metadata.yaml (flm reindex). A whole file's summary is written anew.
        ValueError: not such a bag (not MCAP, not its layout, compressed chunks)."""
        path = Path(path)
        files = sorted(path.glob("*.mcap"))
        if len(files) != 1:
            raise ValueError(f"{path}: not a bag of one .mcap file (found {len(files)})")
        state = scan_for_resume(files[0])
        self = cls.__new__(cls)
        self.path = path
        self.clock = clock
        self.file_name = files[0].name
        self.topics = state.topics
        self.custom_data = state.custom_data
        raw = files[0].open("r+b")
        raw.truncate(state.keep)
        crc = 0
        raw.seek(0)
        while block := raw.read(1 << 20):
            crc = zlib.crc32(block, crc)
        self._io = _CrcFile(raw)
        self._io.crc = crc
        self._schemas = state.schemas
        self._channels = state.channels
        self._early_metadata = state.early_metadata
        self._chunk_opened = clock.monotonic()
        self._chunk = Chunk()
        self._chunk_indexes = []
        self.counts = [0] * len(self.topics)
        self.start = 2**63 - 1
        self.end = 0
        self.closed = False
        for chunk in state.chunks:
            for channel, entries in chunk.chunk.index.items():
                self.counts[channel - 1] += len(entries)
            self.start = min(self.start, chunk.chunk.start)
            self.end = max(self.end, chunk.chunk.end)
            if chunk.offset_map is None:  # the last chunk, its indexes lost: written again
                self._write_indexes(chunk.chunk, chunk.at, chunk.records_size)
            else:
                self._chunk_indexes.append(self._chunk_index(
                    chunk.chunk, chunk.at, chunk.end, chunk.offset_map, chunk.indexes_size,
                    chunk.records_size))
        return self, state.resumed

    def info(self) -> dict[str, Any]:
        """The rosbag2_bagfile_information of what is written so far."""
        start = self.start if self.start <= self.end else 0
        return bagfile_information("mcap", self.file_name, start, max(0, self.end - start), [
            (t.name, t.msgtype, t.qos, t.type_hash, count)
            for t, count in zip(self.topics, self.counts, strict=True)], self.custom_data)

    def close(self) -> None:
        """Write the last chunk, the summary, the footer and metadata.yaml. OSError (a full
        disk): the file is closed as it is, readable up to its last whole chunk and made whole
        by :meth:`resume` (flm reindex)."""
        if self.closed:
            return
        self.closed = True
        try:
            self._finish()
        finally:
            with suppress(OSError):
                self._io.close()
        (self.path / "metadata.yaml").write_text(_yaml(self.info()))

    def abort(self) -> None:
        """Close the file as it is, without a summary (what a killed writer leaves)."""
        self.closed = True
        with suppress(OSError):
            self._io.close()

    def _finish(self) -> None:
        self._close_chunk()
        info = self.info()
        io = self._io
        metadata_start = io.tell()
        # the bare BagMetadata mapping: rosbag2_storage_mcap decodes the record that way (and
        # rosbags writes it so); the rosbag2_bagfile_information key is metadata.yaml's only
        io.write(mcap_record(OP_METADATA, pack_string("rosbag2") + pack_map(
            [(pack_string("serialized_metadata"),
              pack_string(_yaml(info["rosbag2_bagfile_information"])))])))
        metadata_end = io.tell()
        io.write(mcap_record(OP_DATA_END, U32.pack(io.crc)))  # the data section's CRC-32
        io.restart()
        summary_start = io.tell()
        groups: list[tuple[int, int, int]] = []
        for opcode, records in ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                                (OP_CHUNK_INDEX, self._chunk_indexes)):
            if records:
                group_start = io.tell()
                io.write(b"".join(records))
                groups.append((opcode, group_start, io.tell() - group_start))
        start = io.tell()
        for offset, length, name in [*self._early_metadata,
                                      (metadata_start, metadata_end - metadata_start, "rosbag2")]:
            io.write(mcap_record(OP_METADATA_INDEX,
                                 U64.pack(offset) + U64.pack(length) + pack_string(name)))
        groups.append((OP_METADATA_INDEX, start, io.tell() - start))
        stats_map = b"".join(U16.pack(i + 1) + U64.pack(c) for i, c in enumerate(self.counts))
        begin, finish = (self.start, self.end) if self.start <= self.end else (0, 0)
        start = io.tell()
        io.write(mcap_record(OP_STATISTICS, (
            U64.pack(sum(self.counts)) + U16.pack(len(self._schemas))
            + U32.pack(len(self._channels)) + U32.pack(0)
            + U32.pack(1 + len(self._early_metadata))
            + U32.pack(len(self._chunk_indexes)) + U64.pack(begin) + U64.pack(finish)
            + U32.pack(len(stats_map)) + stats_map)))
        groups.append((OP_STATISTICS, start, io.tell() - start))
        summary_offset_start = io.tell()
        for opcode, group_start, length in groups:
            io.write(mcap_record(OP_SUMMARY_OFFSET,
                                 bytes([opcode]) + U64.pack(group_start) + U64.pack(length)))
        footer = (bytes([OP_FOOTER]) + U64.pack(8 + 8 + 4) + U64.pack(summary_start)
                  + U64.pack(summary_offset_start))
        io.write(footer + U32.pack(zlib.crc32(footer, io.crc)))  # the summary's CRC-32
        io.write(MAGIC)
        io.flush()

    def __enter__(self) -> McapBagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
