"""Reading a rosbag2 bag for analysis: rosbags for whole bags (MCAP or sqlite3, ours or
`ros2 bag record`'s), a record-by-record scan for an MCAP file cut short (a killed recorder:
no summary, no footer, no metadata.yaml), and each topic's samples as numpy columns. No rclpy.

Every problem is a :class:`BagError` whose message names the bag and what is wrong; nothing
here lets a traceback reach a user.
"""

from __future__ import annotations

import array
import mmap
import os
import struct
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.rosbag2 import Reader

from flm_common.bag.mcap_parts import CUSTOM_METADATA
from flm_common.bag.mcap_records import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_FOOTER,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    U16,
    U32,
    U64,
    read_string,
)
from flm_common.bag.topics import typestore
from flm_common.cdr_template import CdrTemplate, sentinel
from flm_common.errors import BagError
from flm_common.stamps import join_stamps, to_ns

__all__ = [
    "Bag",
    "BagError",
    "Messages",
    "Rows",
    "columns",
    "corrupt_chunks",
    "header_stamps",
    "mcap_chunks",
    "open_bag",
    "scan_mcap",
]


class Rows(Sequence[bytes]):
    """A topic's serialized messages, kept packed while they all have the first one's size
    (the contract's high-rate messages do): no object per message, so an hour of 1 kHz data
    fits in memory. Behaves as a list of bytes."""

    def __init__(self) -> None:
        self.size: int | None = None
        self.packed = bytearray()
        self.packed_count = 0
        self.loose: list[bytes] | None = None

    def append(self, raw: bytes | memoryview) -> None:
        """Take the next block of raw messages."""
        if self.loose is not None:
            self.loose.append(bytes(raw))
            return
        if self.size is None:
            self.size = len(raw)
        if len(raw) != self.size:
            self.loose = list(self)
            self.loose.append(bytes(raw))
            self.packed = bytearray()
            return
        self.packed += raw
        self.packed_count += 1

    def __len__(self) -> int:
        return len(self.loose) if self.loose is not None else self.packed_count

    def __getitem__(self, i: int) -> bytes:  # type: ignore[override]
        if self.loose is not None:
            return self.loose[i]
        i = i + self.packed_count if i < 0 else i
        return bytes(self.packed[i * self.size:(i + 1) * self.size])  # type: ignore[operator]

    def __iter__(self) -> Iterator[bytes]:
        return (self[i] for i in range(len(self)))

    def table(self) -> npt.NDArray[np.uint8] | None:
        """The packed messages as an (n, size) array, or None when their sizes differ."""
        if self.loose is not None or self.size is None:
            return None
        return np.frombuffer(self.packed, dtype=np.uint8).reshape(self.packed_count, self.size)


#: a topic's serialized messages: a list, or Rows (packed)
Messages = Sequence[bytes]


@dataclass
class Bag:
    """A bag read whole: topics, counts, times, set-up, raw messages per topic; whether it was
    cut."""

    path: Path
    storage: str  # mcap or sqlite3
    topics: dict[str, str] = field(default_factory=dict)  # topic -> msgtype
    counts: dict[str, int] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    truncated: bool = False  # cut short: read up to where it ends
    #: MCAP chunks whose CRC-32 does not match their records (damaged on the disk): left out,
    #: the rest read; each a line saying where
    corrupt: list[str] = field(default_factory=list)
    #: the contract's relative names of topics recorded under a namespace (/flm/laser/tip)
    aliases: dict[str, str] = field(default_factory=dict)
    _messages: dict[str, list[tuple[int, bytes]]] | None = None  # the scan's, by topic

    def raw(self, topic: str) -> tuple[npt.NDArray[np.int64], Messages]:
        """Bag timestamps [ns] and serialized messages of one topic, in time order."""
        return self.raw_many([topic])[topic]

    def raw_many(self, topics: list[str]
                 ) -> dict[str, tuple[npt.NDArray[np.int64], Messages]]:
        """:meth:`raw` of several topics in one pass over the bag."""
        for topic in topics:
            if topic not in self.topics:
                raise BagError(f"{self.path}: no topic {topic!r} (it has "
                               f"{sorted(self.topics)})")
        real = {t: self.aliases.get(t, t) for t in topics}
        if self._messages is not None:
            out: dict[str, tuple[npt.NDArray[np.int64], Messages]] = {}
            for topic in topics:
                items = sorted(self._messages.get(real[topic], []), key=lambda m: m[0])
                out[topic] = (np.array([t for t, _ in items], dtype=np.int64),
                              [d for _, d in items])
            return out
        # 8 bytes a stamp, not a Python int's 36: an hour at 1 kHz is 3.6 million of them
        stamps = {real[t]: array.array("q") for t in topics}
        rows = {real[t]: Rows() for t in topics}
        try:
            with Reader(self.path) as reader:
                connections = [c for c in reader.connections if c.topic in stamps]
                for connection, ts, raw in reader.messages(connections=connections):
                    stamps[connection.topic].append(ts)
                    rows[connection.topic].append(raw)
        except Exception as exc:  # rosbags raises its own errors, and OSError, struct.error
            raise BagError(f"{self.path}: reading {topics}: {exc}") from exc
        return {t: (np.frombuffer(stamps[real[t]], dtype=np.int64).copy(), rows[real[t]])
                for t in topics}

    def timeline(self, topics: list[str]) -> Iterator[tuple[int, str, bytes]]:
        """(bag time [ns], topic, serialized message) of ``topics``, in time order."""
        import heapq

        def stream(topic: str) -> Iterator[tuple[int, str, bytes]]:
            stamps, data = self.raw(topic)
            for t, d in zip(stamps.tolist(), data, strict=True):
                yield int(t), topic, d

        yield from heapq.merge(*(stream(t) for t in topics), key=lambda m: m[0])

    def deserialize(self, topic: str, data: bytes) -> Any:
        """One message of ``topic`` decoded from its CDR bytes."""
        try:
            return typestore().deserialize_cdr(data, self.topics[topic])
        except Exception as exc:
            raise BagError(f"{self.path}: a {self.topics[topic]} message on {topic} does not "
                           f"decode: {exc}") from exc

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """``topic``'s messages decoded, with their stamps [ns]."""
        stamps, data = self.raw(topic)
        for ts, raw in zip(stamps.tolist(), data, strict=True):
            yield ts, self.deserialize(topic, raw)


def open_bag(path: str | Path) -> Bag:
    """Read a bag (a folder or its .mcap/.db3 file); a cut MCAP is read up to its last whole record.
    BagError says why not."""
    bag = _open(Path(path))
    _alias_namespaced(bag)
    return bag


def _alias_namespaced(bag: Bag) -> None:
    """`ros2 bag record` in a namespace stores absolute names (/flm/laser/tip): give each
    contract topic found that way its relative name too, when that is unambiguous."""
    from flm_common import contract

    for spec in contract.TOPICS:
        name = spec.name
        if name.startswith("/") or name in bag.topics:
            continue
        matches = [t for t in bag.topics if t.startswith("/") and t.endswith("/" + name)]
        if len(matches) == 1:
            bag.aliases[name] = matches[0]
            bag.topics[name] = bag.topics[matches[0]]
            bag.counts[name] = bag.counts.get(matches[0], 0)


def _open(path: Path) -> Bag:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    directory = path if path.is_dir() else path.parent
    mcaps = sorted(directory.glob("*.mcap")) if path.is_dir() else [path]
    # a chunk damaged on the disk: rosbags would hand its bytes on as they are; the scan
    # leaves it out and says so
    damaged = len(mcaps) == 1 and mcaps[0].suffix == ".mcap" and bool(corrupt_chunks(mcaps[0]))
    if ((directory / "metadata.yaml").exists() or not mcaps) and not damaged:
        try:
            return _open_with_rosbags(directory)
        except BagError:
            if not mcaps:
                raise
    if len(mcaps) != 1 or mcaps[0].suffix != ".mcap":
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml and not one .mcap file)")
    return scan_mcap(mcaps[0])


def _open_with_rosbags(directory: Path) -> Bag:
    try:
        with Reader(directory) as reader:
            bag = Bag(directory, _storage_of(directory))
            for c in reader.connections:
                bag.topics[c.topic] = c.msgtype
                bag.counts[c.topic] = bag.counts.get(c.topic, 0) + c.msgcount
            bag.custom_data = dict(reader.storage.metadata.custom or {})
    except Exception as exc:
        raise BagError(f"{directory}: cannot be read as a rosbag2 bag: {exc}") from exc
    return bag


def mcap_chunks(data: bytes | mmap.mmap) -> Iterator[tuple[int, int, int, int, bool]]:
    """Each top-level chunk of an MCAP file: its offset, its stored CRC, where its records
    start and end, and whether it is uncompressed."""
    view = memoryview(data)
    at = len(MAGIC)
    while at + 9 <= len(data):
        opcode = data[at]
        (length,) = U64.unpack_from(data, at + 1)
        body = at + 9
        if body + length > len(data) or opcode == OP_FOOTER:
            return
        if opcode == OP_CHUNK:
            (crc,) = U32.unpack_from(data, body + 24)
            compression, rest = read_string(bytes(view[body + 28:body + 32 + 64]), 0)
            size_at = body + 28 + rest
            (size,) = U64.unpack_from(data, size_at)
            yield at, crc, size_at + 8, size_at + 8 + size, compression == ""
        at = body + length


def corrupt_chunks(file: Path) -> list[str]:
    """The chunks of an MCAP file whose CRC-32 does not match their (uncompressed) records,
    one line each; a CRC of 0 is not checked (MCAP: not computed)."""
    try:
        with file.open("rb") as f:
            if os.fstat(f.fileno()).st_size < len(MAGIC):
                return []
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
                view = memoryview(data)
                try:
                    return [f"{file}: the chunk at byte {at} is damaged (CRC mismatch): left "
                            "out" for at, crc, start, end, plain in mcap_chunks(data)
                            if crc and plain and zlib.crc32(view[start:end]) != crc]
                finally:
                    view.release()
    except (OSError, ValueError, struct.error):
        return []


def _storage_of(directory: Path) -> str:
    return "mcap" if list(directory.glob("*.mcap")) else "sqlite3"


def scan_mcap(file: Path) -> Bag:
    """Every complete record of an MCAP file from its start, so a file without its summary
    (its writer was killed) is read up to its last whole record."""
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise BagError(f"{file}: {exc}") from exc
    if not data.startswith(MAGIC):
        raise BagError(f"{file}: not an MCAP file")
    bag = Bag(file.parent, "mcap", _messages={})
    channels: dict[int, str] = {}
    schemas: dict[int, str] = {}
    at = len(MAGIC)
    truncated = True
    while at + 9 <= len(data):
        opcode = data[at]
        (length,) = U64.unpack_from(data, at + 1)
        body_at = at + 9
        if body_at + length > len(data):
            break
        body = data[body_at:body_at + length]
        at = body_at + length
        try:
            if opcode == OP_FOOTER:  # the file is whole
                truncated = False
                break
            _record(opcode, body, bag, channels, schemas)
        except (struct.error, UnicodeDecodeError, IndexError) as exc:
            raise BagError(f"{file}: a corrupt record at byte {body_at - 9}: {exc}") from exc
    bag.truncated = truncated
    if not bag.topics:
        raise BagError(f"{file}: holds no complete channel (the recorder stopped at once?)")
    return bag


def _record(opcode: int, body: bytes, bag: Bag, channels: dict[int, str],
            schemas: dict[int, str]) -> None:
    if opcode == OP_SCHEMA:
        (sid,) = U16.unpack_from(body, 0)
        name, _ = read_string(body, 2)
        schemas[sid] = name
    elif opcode == OP_CHANNEL:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, _ = read_string(body, 4)
        channels[cid] = topic
        bag.topics[topic] = schemas.get(sid, "")
        bag.counts.setdefault(topic, 0)
        assert bag._messages is not None
        bag._messages.setdefault(topic, [])
    elif opcode == OP_MESSAGE:
        cid, _, log_time = struct.unpack_from("<HIQ", body, 0)
        topic = channels[cid]
        bag._messages[topic].append((log_time, body[22:]))  # type: ignore[index]
        bag.counts[topic] += 1
    elif opcode == OP_CHUNK:
        compression, at = read_string(body, 28)
        (size,) = U64.unpack_from(body, at)
        records = body[at + 8:at + 8 + size]
        (crc,) = U32.unpack_from(body, 24)
        if crc and not compression and zlib.crc32(records) != crc:
            bag.corrupt.append(f"{bag.path}: a chunk is damaged (CRC mismatch): left out")
            return
        if compression:
            from rosbags.rosbag2.storage_mcap import decompress

            (uncompressed,) = U64.unpack_from(body, 16)
            records = decompress(records, compression, uncompressed, 0)
        inner = 0
        while inner + 9 <= len(records):
            (n,) = U64.unpack_from(records, inner + 1)
            _record(records[inner], records[inner + 9:inner + 9 + n], bag, channels, schemas)
            inner += 9 + n
    elif opcode == OP_METADATA:
        name, at = read_string(body, 0)
        if name == CUSTOM_METADATA:
            (size,) = U32.unpack_from(body, at)
            at += 4
            end = at + size
            while at < end:
                key, at = read_string(body, at)
                value, at = read_string(body, at)
                bag.custom_data[key] = value


# -- columns ---------------------------------------------------------------------------------
def _stamp(msg: Any) -> int:
    return to_ns(msg.header.stamp)


def _template(msgtype: str, first: Any) -> tuple[CdrTemplate, list[str]]:
    """A template of the fixed layout of the topic's first message, found from sentinels."""
    store = typestore()
    cls = store.types[msgtype]
    header = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]
    stamp = time_cls(sec=int(sentinel("<i4", 0)), nanosec=int(sentinel("<u4", 0)))
    fields = [("sec", "<i4", 0), ("nanosec", "<u4", 0)]
    if msgtype == "sensor_msgs/msg/Range":
        proto = cls(header=header(stamp=stamp, frame_id=first.header.frame_id),
                    radiation_type=first.radiation_type, field_of_view=first.field_of_view,
                    min_range=first.min_range, max_range=first.max_range,
                    range=np.float32(sentinel("<f4", 0)), variance=first.variance)
        fields.append(("range", "<f4", 0))
        names = ["range"]
    else:  # JointState
        n = len(first.name)
        arrays = {a: np.array([sentinel("<f8", k * n + j) for j in range(n)])
                  if len(getattr(first, a)) == n else np.zeros(0)
                  for k, a in enumerate(("position", "velocity", "effort"))}
        proto = cls(header=header(stamp=stamp, frame_id=first.header.frame_id),
                    name=list(first.name), **arrays)
        names = []
        for k, a in enumerate(("position", "velocity", "effort")):
            if len(arrays[a]):
                for j in range(n):
                    fields.append((f"{a}{j}", "<f8", k * n + j))
                    names.append(f"{a}{j}")
    data = bytes(store.serialize_cdr(proto, msgtype))
    return CdrTemplate(data, fields), names


def header_stamps(bag: Bag, topic: str,
                  raw: tuple[npt.NDArray[np.int64], Messages] | None = None
                  ) -> npt.NDArray[np.int64] | None:
    """The header stamps [ns] of a topic whose type starts with a std_msgs/Header, read
    straight from the serialized messages (the stamp opens them, after the CDR encapsulation);
    None for a type without one. ``raw``: the topic's :meth:`Bag.raw`, when already read."""
    fields = typestore().fielddefs[bag.topics[topic]][1]
    if not fields or fields[0][0] != "header" or fields[0][1][1] != "std_msgs/msg/Header":
        return None
    _, data = raw if raw is not None else bag.raw(topic)
    if not data:
        return np.zeros(0, dtype=np.int64)
    table = data.table() if isinstance(data, Rows) else None
    if table is None or table[0, 1] != 1:  # sizes differ, or not little-endian CDR
        return np.array([_stamp(bag.deserialize(topic, d)) for d in data], dtype=np.int64)
    sec = np.ascontiguousarray(table[:, 4:8]).view("<i4").ravel().astype(np.int64)
    nanosec = np.ascontiguousarray(table[:, 8:12]).view("<u4").ravel().astype(np.int64)
    return join_stamps(sec, nanosec)


def columns(bag: Bag, topic: str,
            raw: tuple[npt.NDArray[np.int64], Messages] | None = None
            ) -> dict[str, npt.NDArray[Any]]:
    """A Range or JointState topic as columns: ``stamp`` [ns, header], ``bag_time`` [ns] and
    the message's numbers (``range``; ``position0``, ``velocity0``, ``effort0`` ...). Decoded in
    bulk from the serialized bytes when every message shares the first's layout, else message
    by message. ``raw``: the topic's :meth:`Bag.raw`, when already read."""
    bag_times, data = raw if raw is not None else bag.raw(topic)
    msgtype = bag.topics[topic]
    out: dict[str, npt.NDArray[Any]] = {"bag_time": bag_times}
    if not data:
        out["stamp"] = np.zeros(0, dtype=np.int64)
        return out
    first = bag.deserialize(topic, data[0])
    if msgtype not in ("sensor_msgs/msg/Range", "sensor_msgs/msg/JointState"):
        raise BagError(f"{bag.path}: {topic} is {msgtype}, not a Range or JointState")
    template, names = _template(msgtype, first)
    try:
        table = data.table() if isinstance(data, Rows) else None
        decoded = template.decode_table(table) if table is not None else template.decode(data)
        out["stamp"] = join_stamps(decoded["sec"], decoded["nanosec"])
        for name in names:
            out[name] = decoded[name].astype(np.float64)
        return out
    except ValueError:
        pass
    msgs = [bag.deserialize(topic, d) for d in data]
    out["stamp"] = np.array([_stamp(m) for m in msgs], dtype=np.int64)
    if msgtype == "sensor_msgs/msg/Range":
        out["range"] = np.array([m.range for m in msgs])
    else:
        for name in names:
            array, j = name[:-1], int(name[-1])
            out[name] = np.array([getattr(m, array)[j] if len(getattr(m, array)) > j
                                  else np.nan for m in msgs])
    return out
