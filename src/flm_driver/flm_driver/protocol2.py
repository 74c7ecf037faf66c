"""DYNAMIXEL Protocol 2.0 framing, both ends: CRC-16, byte stuffing, instruction and status
packets, and a stream parser that resynchronises after garbage.

The driver talks through ROBOTIS' dynamixel-sdk; this module is what the servo side needs (the
emulator) and what tests use to check bytes on the wire. Source: e-manual
``docs/en/dxl/protocol2.md`` (docs/sources.md, section 3). Pure Python.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

__all__ = ["BROADCAST_ID", "HEADER", "MAX_ID", "STATUS", "Instruction", "Packet", "PacketReader",
           "StatusError", "crc16", "instruction_packet", "status_packet", "stuff", "unstuff"]

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
STATUS = 0x55


class Instruction:
    """Protocol 2.0 instruction codes (sources.md section 3)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    BULK_READ = 0x92
    BULK_WRITE = 0x93


class StatusError:
    """The status packet's error byte: bit 7 Alert, bits 0-6 a code."""

    ALERT = 0x80
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """CRC-16/BUYPASS (polynomial 0x8005, initial 0, not reflected) as Protocol 2.0 uses it."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD inside instruction + parameters."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    """A packet's body with its byte stuffing removed."""
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def _packet(servo_id: int, body: bytes) -> bytes:
    body = stuff(body)
    frame = HEADER + bytes([servo_id]) + (len(body) + 2).to_bytes(2, "little") + body
    return frame + crc16(frame).to_bytes(2, "little")


def instruction_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet: header, id, length, instruction, stuffed parameters, CRC."""
    return _packet(servo_id, bytes([instruction]) + params)


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet: header, id, length, 0x55, error, stuffed parameters, CRC."""
    return _packet(servo_id, bytes([STATUS, error]) + params)


@dataclass(frozen=True)
class Packet:
    """One packet parsed: id, instruction, parameters, error."""

    servo_id: int
    instruction: int  # STATUS for a status packet
    params: bytes  # unstuffed; for a status packet, after the error byte
    error: int = 0


class PacketReader:
    """Feed bytes as they arrive; iterate complete, CRC-checked packets. Garbage before a header
    and packets with a bad CRC are skipped and counted."""

    #: longer than any packet the rig exchanges; a corrupt length field must not stall the parser
    MAX_LENGTH = 1024

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.crc_errors = 0
        self.skipped_bytes = 0

    def feed(self, data: bytes) -> Iterator[Packet]:
        """The whole packets in the bytes so far (garbage and bad CRCs skipped)."""
        self._buffer += data
        while True:
            start = self._buffer.find(HEADER)
            if start < 0:
                # keep a possible partial header at the end
                keep = 3 if self._buffer.endswith((b"\xff\xff\xfd", b"\xff\xff", b"\xff")) else 0
                drop = len(self._buffer) - min(keep, len(self._buffer))
                self.skipped_bytes += drop
                del self._buffer[:drop]
                return
            if start:
                self.skipped_bytes += start
                del self._buffer[:start]
            if len(self._buffer) < 7:
                return
            length = int.from_bytes(self._buffer[5:7], "little")
            if length < 3 or length > self.MAX_LENGTH:
                self.skipped_bytes += 1
                del self._buffer[:1]
                continue
            end = 7 + length
            if len(self._buffer) < end:
                return
            frame = bytes(self._buffer[:end])
            if crc16(frame[:-2]) != int.from_bytes(frame[-2:], "little"):
                self.crc_errors += 1
                del self._buffer[:1]
                continue
            del self._buffer[:end]
            body = unstuff(frame[7:-2])
            if body[0] == STATUS:
                if len(body) < 2:
                    continue
                yield Packet(frame[4], STATUS, body[2:], body[1])
            else:
                yield Packet(frame[4], body[0], body[1:])
