"""Reading back what flm's MCAP writer (flm_common.bag.mcap_writer) left on the disk when it
could not finish (SIGKILL, a power cut, a full disk), so that the writer can pick it up and
close it: every whole record from the start of the file, where the last one ends, and each chunk's
message index (the one on the disk when it is whole, else rebuilt from the chunk's records).
The layout is the MCAP spec's (https://mcap.dev/spec) as the writer writes it: schemas and
channels first, ids 1..n, uncompressed chunks each followed by its message indexes. No rclpy."""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from flm_common.bag.mcap_parts import CUSTOM_METADATA, BagTopic, Chunk, Resumed
from flm_common.bag.mcap_records import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
    RECORD_HEAD,
    U16,
    U32,
    U64,
    read_string,
)

__all__ = ["ResumeChunk", "ResumeState", "scan_for_resume"]

_MESSAGE_HEAD = struct.Struct("<HIQ")  # channel, sequence, log time


@dataclass
class ResumeChunk:
    """A whole chunk found in a cut file: where it is, its records' size, its index."""

    at: int  # the chunk record's offset in the file
    end: int  # where the chunk record ends
    chunk: Chunk  # its message index, start and end times
    records_size: int
    offset_map: bytes | None  # its message indexes' offsets, None when they must be rewritten
    indexes_size: int


@dataclass
class ResumeState:
    """What a scan of a cut file found: topics, schemas, channels, chunks, the counts, where the
    whole records end."""

    topics: list[BagTopic] = field(default_factory=list)
    schemas: list[bytes] = field(default_factory=list)  # the records, as written
    channels: list[bytes] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)
    early_metadata: list[tuple[int, int, str]] = field(default_factory=list)
    chunks: list[ResumeChunk] = field(default_factory=list)
    keep: int = 0  # the file is cut here
    resumed: Resumed = field(default_factory=lambda: Resumed(0, 0, 0, False))


def _map(body: bytes, at: int) -> tuple[dict[str, str], int]:
    (size,) = U32.unpack_from(body, at)
    at += 4
    end = at + size
    out = {}
    while at < end:
        key, at = read_string(body, at)
        out[key], at = read_string(body, at)
    return out, end


def _chunk_index(records: bytes) -> Chunk:
    chunk = Chunk()
    at = 0
    while at + RECORD_HEAD <= len(records):
        (length,) = U64.unpack_from(records, at + 1)
        if records[at] == OP_MESSAGE:
            channel, _, log_time = _MESSAGE_HEAD.unpack_from(records, at + RECORD_HEAD)
            chunk.index.setdefault(channel, []).append((log_time, at))
        at += RECORD_HEAD + length
    times = [ts for entries in chunk.index.values() for ts, _ in entries]
    chunk.start, chunk.end = (min(times), max(times)) if times else (0, 0)
    return chunk


def scan_for_resume(file: Path) -> ResumeState:
    """ValueError: not an MCAP file of this writer's layout."""
    data = Path(file).read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{file}: not an MCAP file")
    state = ResumeState()
    schemas: dict[int, tuple[str, str]] = {}
    at = len(MAGIC)
    keep = at
    corrupt = 0
    whole = False
    pending: ResumeChunk | None = None  # the last chunk, until its message indexes are read
    pending_channels: set[int] = set()
    while at + RECORD_HEAD <= len(data):
        opcode = data[at]
        (length,) = U64.unpack_from(data, at + 1)
        body_at = at + RECORD_HEAD
        if body_at + length > len(data):
            break  # half written
        body = data[body_at:body_at + length]
        end = body_at + length
        if pending is not None and opcode != OP_MESSAGE_INDEX:
            if pending_channels:  # its indexes were cut: rewrite them
                break
            pending = None
        if opcode in (OP_DATA_END, OP_FOOTER):
            whole = True
            break
        try:
            if opcode == OP_HEADER:
                profile, _ = read_string(body, 0)
                if profile != "ros2":
                    raise ValueError(f"{file}: an MCAP file of profile {profile!r}, not ros2")
            elif opcode == OP_SCHEMA:
                (sid,) = U16.unpack_from(body, 0)
                name, k = read_string(body, 2)
                _, k = read_string(body, k)
                (size,) = U32.unpack_from(body, k)
                schemas[sid] = (name, body[k + 4:k + 4 + size].decode())
                state.schemas.append(data[at:end])
            elif opcode == OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", body, 0)
                topic, k = read_string(body, 4)
                _, k = read_string(body, k)
                meta, _ = _map(body, k)
                if cid != len(state.topics) + 1 or sid not in schemas:
                    raise ValueError(f"{file}: channel {cid} is not in flm's writer's layout "
                                     "(ids 1..n, each after its schema): use ros2 bag reindex")
                msgtype, msgdef = schemas[sid]
                state.topics.append(BagTopic(
                    topic, msgtype, msgdef, meta.get("topic_type_hash", ""),
                    list(yaml.safe_load(meta.get("offered_qos_profiles", "[]")) or [])))
                state.channels.append(data[at:end])
            elif opcode == OP_METADATA:
                name, k = read_string(body, 0)
                if name == "rosbag2":  # written by close(), with the summary: written again
                    whole = True
                    break
                if name == CUSTOM_METADATA:
                    values, _ = _map(body, k)
                    state.custom_data.update(values)
                    state.early_metadata.append((at, end - at, name))
            elif opcode == OP_CHUNK:
                compression, k = read_string(body, 28)
                if compression:
                    raise ValueError(f"{file}: {compression} chunks: flm's writer writes none "
                                     "(use ros2 bag reindex)")
                (size,) = U64.unpack_from(body, k)
                records = body[k + 8:k + 8 + size]
                (crc,) = U32.unpack_from(body, 24)
                if crc and zlib.crc32(records) != crc:
                    corrupt += 1  # damaged on the disk: kept in the file, left out of the index
                else:
                    chunk = _chunk_index(records)
                    if chunk.index:
                        pending = ResumeChunk(at, end, chunk, len(records), b"", 0)
                        pending_channels = set(chunk.index)
                        state.chunks.append(pending)
            elif opcode == OP_MESSAGE_INDEX and pending is not None:
                (channel,) = U16.unpack_from(body, 0)
                pending_channels.discard(channel)
                assert pending.offset_map is not None
                pending.offset_map += U16.pack(channel) + U64.pack(at)
                pending.indexes_size += end - at
        except (struct.error, UnicodeDecodeError, IndexError, yaml.YAMLError):
            break  # garbage where a record should be: the file ends before it
        at = keep = end
    if pending is not None and pending_channels:
        pending.offset_map = None
        pending.indexes_size = 0
        keep = pending.end
    state.keep = keep
    if not state.topics:
        raise ValueError(f"{file}: holds no complete channel (the recorder stopped at once?)")
    messages = sum(len(e) for c in state.chunks for e in c.chunk.index.values())
    state.resumed = Resumed(messages, 0 if whole else len(data) - keep, corrupt, whole)
    return state
