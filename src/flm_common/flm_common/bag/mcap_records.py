"""The MCAP format's primitives (https://mcap.dev/spec), one set for flm's writer
(flm_common.bag.mcap_writer) and its reader of cut files (flm_common.bag.reader.scan_mcap):
the magic, the record opcodes, little-endian integers, length-prefixed strings and maps,
records."""

from __future__ import annotations

import struct
from collections.abc import Iterable

__all__ = ["MAGIC", "OP_CHANNEL", "OP_CHUNK", "OP_CHUNK_INDEX", "OP_DATA_END", "OP_FOOTER",
           "OP_HEADER", "OP_MESSAGE", "OP_MESSAGE_INDEX", "OP_METADATA", "OP_METADATA_INDEX",
           "OP_SCHEMA", "OP_STATISTICS", "OP_SUMMARY_OFFSET", "RECORD_HEAD", "pack_map",
           "pack_string", "read_string", "record"]

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

U16, U32, U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
#: a record's opcode and length, before its content
RECORD_HEAD = 9


def pack_string(value: str) -> bytes:
    """A length-prefixed UTF-8 string (MCAP's ``String``)."""
    data = value.encode()
    return U32.pack(len(data)) + data


def read_string(buf: bytes, at: int) -> tuple[str, int]:
    """The string at ``at`` and the offset after it."""
    (n,) = U32.unpack_from(buf, at)
    return buf[at + 4:at + 4 + n].decode(), at + 4 + n


def pack_map(pairs: Iterable[tuple[bytes, bytes]]) -> bytes:
    """A map of already packed keys and values."""
    body = b"".join(k + v for k, v in pairs)
    return U32.pack(len(body)) + body


def record(opcode: int, content: bytes) -> bytes:
    """One MCAP record: opcode, content length, content."""
    return bytes([opcode]) + U64.pack(len(content)) + content
