"""The serial DAQ's binary frame (docs/daq-protocol.md): encoding, and a stream parser that
resynchronises after corrupt bytes and counts every lost frame. Pure.

One frame per sample, little-endian::

    0      2   sync 0xA5 0x5A
    2      1   version (1)
    3      1   number of analog channels N (1..8)
    4      4   sequence number, +1 per frame (wraps at 2**32)
    8      4   device time of the sample [us] (wraps at 2**32, about 71.6 min)
    12     2N  ADC counts, one unsigned 16-bit value per channel
    12+2N  1   digital inputs (bit k = input k; the servo's trigger on the configured bit)
    13+2N  1   status bits (bit 0 ADC overrun, bit 1 a channel saturated, bit 2 reference fault)
    14+2N  2   CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 2 .. 13+2N
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Iterator
from dataclasses import dataclass

__all__ = ["MAX_CHANNELS", "SYNC", "VERSION", "Frame", "FrameParser", "ParserCounters",
           "TimeUnwrapper", "crc16_ccitt", "encode_frame", "frame_size"]

SYNC = b"\xa5\x5a"
VERSION = 1
MAX_CHANNELS = 8
_HEAD = struct.Struct("<BBII")  # version, channels, sequence, device time


def frame_size(channels: int) -> int:
    """Bytes of one frame with ``channels`` analog channels."""
    return 16 + 2 * channels


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF): binascii's C implementation of it."""
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True)
class Frame:
    """One DAQ frame: sequence, device time, the channels' counts, the digital inputs, status."""

    sequence: int
    device_time_us: int
    counts: tuple[int, ...]
    digital: int
    status: int


def encode_frame(frame: Frame) -> bytes:
    """A frame's bytes, CRC included."""
    n = len(frame.counts)
    if not 1 <= n <= MAX_CHANNELS:
        raise ValueError(f"a frame holds 1 to {MAX_CHANNELS} channels, got {n}")
    body = (_HEAD.pack(VERSION, n, frame.sequence & 0xFFFFFFFF,
                       frame.device_time_us & 0xFFFFFFFF)
            + struct.pack(f"<{n}H", *frame.counts) + bytes([frame.digital, frame.status]))
    return SYNC + body + crc16_ccitt(body).to_bytes(2, "little")


@dataclass
class ParserCounters:
    """The parser's counters: frames, CRC errors, skipped bytes, lost frames."""

    frames: int = 0
    crc_errors: int = 0
    skipped_bytes: int = 0
    lost_frames: int = 0  # from sequence jumps
    restarts: int = 0  # the sequence went backwards: the device restarted


class FrameParser:
    """Feed bytes as they arrive; get the frames that pass every check, in order.

    A candidate frame must start with the sync word, carry version 1 and a channel count of
    ``channels``, and match its CRC; anything else costs one byte and the search goes on, so a
    corrupt or truncated frame never yields a value. A jump in the sequence number counts the
    frames in between as lost."""

    def __init__(self, channels: int) -> None:
        if not 1 <= channels <= MAX_CHANNELS:
            raise ValueError(f"channels must be 1-{MAX_CHANNELS}, got {channels}")
        self.channels = channels
        self.size = frame_size(channels)
        self._unpack = struct.Struct(f"<{channels}H").unpack_from
        self._buffer = bytearray()
        self.counters = ParserCounters()
        self._last_sequence: int | None = None

    def feed(self, data: bytes) -> Iterator[Frame]:
        """The whole frames in the bytes so far (resynchronised after garbage)."""
        buf = self._buffer
        buf += data
        size = self.size
        c = self.counters
        while True:
            start = buf.find(SYNC)
            if start < 0:
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                c.skipped_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return
            if start:
                c.skipped_bytes += start
                del buf[:start]
            if len(buf) < size:
                return
            version, n, sequence, device_us = _HEAD.unpack_from(buf, 2)
            if version != VERSION or n != self.channels:
                c.skipped_bytes += 1
                del buf[:1]
                continue
            crc = int.from_bytes(buf[size - 2:size], "little")
            if binascii.crc_hqx(buf[2:size - 2], 0xFFFF) != crc:
                c.crc_errors += 1
                c.skipped_bytes += 1
                del buf[:1]
                continue
            counts = self._unpack(buf, 12)
            digital, status = buf[12 + 2 * n], buf[13 + 2 * n]
            del buf[:size]
            if self._last_sequence is not None:
                jump = (sequence - self._last_sequence) & 0xFFFFFFFF
                if jump == 0 or jump >= 1 << 31:
                    c.restarts += 1
                else:
                    c.lost_frames += jump - 1
            self._last_sequence = sequence
            c.frames += 1
            yield Frame(sequence, device_us, counts, digital, status)


class TimeUnwrapper:
    """A wrapping microsecond counter as seconds on a continuous axis."""

    def __init__(self, bits: int = 32) -> None:
        self.modulus = 1 << bits
        self._last: int | None = None
        self._offset = 0

    def __call__(self, value_us: int) -> float:
        """The device time [s] of the counter's value, unwrapped."""
        if self._last is not None and value_us < self._last and \
                self._last - value_us > self.modulus // 2:
            self._offset += self.modulus
        self._last = value_us
        return (value_us + self._offset) * 1e-6
