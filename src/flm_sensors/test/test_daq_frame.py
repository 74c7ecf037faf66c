"""The serial DAQ's frames: encoding, CRC, and a parser that never yields a damaged frame."""

from __future__ import annotations

import random

import pytest

from flm_sensors.daq_frame import (
    Frame,
    FrameParser,
    TimeUnwrapper,
    crc16_ccitt,
    encode_frame,
    frame_size,
)


def frames(n: int, start: int = 0) -> list[Frame]:
    return [Frame(start + i, 1000 * (start + i), (i * 7 % 65536, 65535 - i), i % 2, 0)
            for i in range(n)]


def test_crc_is_ccitt_false() -> None:
    assert crc16_ccitt(b"123456789") == 0x29B1


@pytest.mark.parametrize("channels", [1, 2, 8])
def test_frames_round_trip(channels: int) -> None:
    frame = Frame(0xFFFFFFFF, 123456789, tuple(range(channels)), 0x81, 0x02)
    data = encode_frame(frame)
    assert len(data) == frame_size(channels)
    assert list(FrameParser(channels).feed(data)) == [frame]


@pytest.mark.parametrize("seed", range(6))
def test_damaged_streams_yield_exactly_the_intact_frames(seed: int) -> None:
    rng = random.Random(seed)
    sent = frames(400)
    stream = bytearray()
    intact = []
    for f in sent:
        data = bytearray(encode_frame(f))
        damage = rng.random()
        if damage < 0.05:
            stream += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        if damage < 0.10:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)  # a flipped bit
        elif damage < 0.15:
            data = data[:rng.randrange(1, len(data))]  # truncated
        elif damage < 0.20:
            continue  # dropped
        else:
            intact.append(f)
        stream += data
    parser = FrameParser(2)
    got = []
    for i in range(0, len(stream), 13):
        got += list(parser.feed(bytes(stream[i:i + 13])))
    # a flipped bit in the sync word or length can hide the frame, never change it
    assert got == intact
    assert parser.counters.frames == len(intact)
    # every frame missing between the first and the last one that came through is counted
    span = sent.index(intact[-1]) - sent.index(intact[0]) + 1
    assert parser.counters.lost_frames == span - len(intact)


def test_a_sequence_jump_counts_the_lost_frames_and_a_restart_is_not_a_loss() -> None:
    parser = FrameParser(2)
    data = b"".join(encode_frame(f) for f in frames(3) + frames(2, start=10) + frames(2))
    list(parser.feed(data))
    assert parser.counters.lost_frames == 7
    assert parser.counters.restarts == 1


def test_random_bytes_alone_yield_nothing() -> None:
    rng = random.Random(9)
    parser = FrameParser(2)
    assert list(parser.feed(bytes(rng.randrange(256) for _ in range(100_000)))) == []
    assert parser.counters.skipped_bytes > 99_000


def test_device_time_unwraps() -> None:
    unwrap = TimeUnwrapper()
    assert unwrap(2**32 - 1000) == pytest.approx((2**32 - 1000) * 1e-6)
    assert unwrap(500) == pytest.approx((2**32 + 500) * 1e-6)


def test_channel_counts_outside_1_to_8_are_refused() -> None:
    with pytest.raises(ValueError):
        FrameParser(0)
    with pytest.raises(ValueError):
        encode_frame(Frame(0, 0, (), 0, 0))
