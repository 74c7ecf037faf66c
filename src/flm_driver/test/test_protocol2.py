"""Protocol 2.0 framing against the e-manual's examples, and the parser on damaged streams."""

from __future__ import annotations

import random

import pytest

from flm_driver.protocol2 import (
    Instruction,
    PacketReader,
    crc16,
    instruction_packet,
    status_packet,
    stuff,
    unstuff,
)


def test_the_e_manuals_ping_examples() -> None:
    # e-manual protocol2: ping to ID 1, and the status of a model-1030 servo, firmware 38
    assert instruction_packet(1, Instruction.PING) == bytes.fromhex("FFFFFD000103000119 4E")
    assert status_packet(1, 0, bytes([0x06, 0x04, 0x26])) == \
        bytes.fromhex("FFFFFD0001070055000604266 55D".replace(" ", ""))


@pytest.mark.parametrize("body", [b"", b"\xff\xff\xfd", b"\x01\xff\xff\xfd\xfd\xff\xff\xfd",
                                  bytes(range(256))])
def test_stuffing_round_trips(body: bytes) -> None:
    stuffed = stuff(body)
    assert b"\xff\xff\xfd" not in stuffed.replace(b"\xff\xff\xfd\xfd", b"")
    assert unstuff(stuffed) == body


def test_a_stuffed_packet_parses_back() -> None:
    params = b"\x10\x00\xff\xff\xfd\x01"
    packet = instruction_packet(3, Instruction.WRITE, params)
    assert b"\xff\xff\xfd\xfd" in packet
    (parsed,) = PacketReader().feed(packet)
    assert (parsed.servo_id, parsed.instruction, parsed.params) == (3, Instruction.WRITE, params)


@pytest.mark.parametrize("seed", range(5))
def test_the_parser_skips_garbage_and_bad_crcs_and_keeps_every_good_packet(seed: int) -> None:
    rng = random.Random(seed)
    good = [instruction_packet(1, Instruction.READ, bytes([i, 2, 4, 0])) for i in range(50)]
    stream = b""
    bad = 0
    for packet in good:
        stream += bytes(rng.randrange(256) for _ in range(rng.randrange(8)))
        if rng.random() < 0.2:
            broken = bytearray(packet)
            broken[-1] ^= 0x55
            stream += bytes(broken)
            bad += 1
        stream += packet
    reader = PacketReader()
    parsed = []
    for i in range(0, len(stream), 7):  # arrives in pieces
        parsed += list(reader.feed(stream[i:i + 7]))
    assert [p.params for p in parsed] == [bytes([i, 2, 4, 0]) for i in range(50)]
    assert reader.crc_errors >= bad


def test_a_huge_length_field_does_not_stall_the_parser() -> None:
    reader = PacketReader()
    junk = b"\xff\xff\xfd\x00\x01\xff\xff"  # header with a 65535-byte length
    packet = instruction_packet(1, Instruction.PING)
    assert [p.instruction for p in reader.feed(junk + packet)] == [Instruction.PING]


def test_crc_of_nothing_is_zero() -> None:
    assert crc16(b"") == 0
