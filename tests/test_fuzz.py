"""Hostile input: random command contents, huge arrays, NaN/inf, negative and zero durations,
wrong joint names and service storms against the hub's command interface (pure, and hub_driver
on the emulated servo), and random bytes at full rate into every serial parser. The driver must
never move outside its limits, nothing may crash, and memory stays bounded.

``FLM_FUZZ_SCALE`` multiplies every size (``make test``: 1; ``make fuzz``: 20)."""

from __future__ import annotations

import itertools
import math
import os
import random
import sys
import time
import tracemalloc
from pathlib import Path

import pytest
from builtin_interfaces.msg import Duration
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from flm_common import contract
from flm_common.move_validation import (
    MoveLimits,
    MoveRejected,
    TrajectoryPoint,
    validate_trajectory,
)
from flm_common.ros_qos import qos_profile
from flm_driver.hub_driver_node import HubDriverNode
from flm_driver.protocol2 import PacketReader, instruction_packet, status_packet
from flm_driver.servo_emulator import EmulatedServo, ServoPty
from flm_sensors.daq_frame import Frame, FrameParser, encode_frame, frame_size
from flm_sensors.ild1402 import CodeDecoder, encode_code

sys.path.insert(0, str(Path(__file__).parent))
from in_process import InProcessNode
from ros_listener import Listener

SCALE = max(1, int(os.environ.get("FLM_FUZZ_SCALE", "1")))
LIMITS = MoveLimits(math.radians(-90), math.radians(90), 2.0, 10.0)
WILD = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e308, -1e308, 5e-324, 1e-9, 0.5, 1.0,
        3.0, 90.0, 1e6]


def wild(rng: random.Random) -> float:
    return rng.choice(WILD) if rng.random() < 0.5 else rng.uniform(-10.0, 10.0)


def random_command(rng: random.Random) -> tuple[list[str], list[TrajectoryPoint]]:
    names = rng.choice([[contract.JOINT_NAME], [], ["elbow"], [contract.JOINT_NAME] * 2,
                        [contract.JOINT_NAME, "x"], ["\x00" * 50], ["hub_joint "]])
    n = rng.choice([0, 1, 1, 1, 2, 5])
    points = [TrajectoryPoint([wild(rng) for _ in range(rng.choice([0, 1, 1, 2]))], wild(rng))
              for _ in range(n)]
    return names, points


def test_random_commands_are_refused_or_stay_inside_every_limit():
    rng = random.Random(1)
    accepted = 0
    for _ in range(5000 * SCALE):
        names, points = random_command(rng)
        start = rng.choice([0.0, 0.5, -1.0])
        try:
            move = validate_trajectory(names, points, start, LIMITS, rng.random() < 0.1)
        except MoveRejected as exc:
            assert str(exc).startswith("rejected: ")
            continue
        accepted += 1
        assert LIMITS.min_position <= move.target <= LIMITS.max_position
        assert math.isfinite(move.duration) and move.duration > 0
        assert move.peak_rate <= LIMITS.max_velocity + 1e-12
        assert move.peak_accel <= LIMITS.max_acceleration + 1e-12
    assert accepted > 0  # the fuzzer does reach valid moves


def test_huge_arrays_are_refused_by_their_length():
    many = [TrajectoryPoint([0.1], 1.0)] * (100_000 * SCALE)
    with pytest.raises(MoveRejected, match=r"has \d+ points"):
        validate_trajectory([contract.JOINT_NAME], many, 0.0, LIMITS, False)
    with pytest.raises(MoveRejected, match="exactly one position"):
        validate_trajectory([contract.JOINT_NAME], [TrajectoryPoint([0.1] * 1_000_000, 1.0)],
                            0.0, LIMITS, False)
    with pytest.raises(MoveRejected, match="joint_names"):
        validate_trajectory(["x"] * 1_000_000, [TrajectoryPoint([0.1], 1.0)], 0.0, LIMITS,
                            False)


def _message(rng: random.Random, huge: bool = False) -> JointTrajectory:
    names, points = random_command(rng)
    msg = JointTrajectory(joint_names=names)
    for p in points:
        t = p.time_from_start
        sec = int(max(-2**31, min(2**31 - 1, t))) if math.isfinite(t) else rng.choice(
            [-2**31, 0, 2**31 - 1])
        msg.points.append(JointTrajectoryPoint(
            positions=list(p.positions) * (200_000 if huge else 1),
            time_from_start=Duration(sec=sec, nanosec=rng.randrange(10**9))))
    return msg


@pytest.mark.slow
def test_hub_driver_under_a_command_storm_stays_inside_its_limits():
    servo = EmulatedServo()
    pty = ServoPty([servo])
    driver = InProcessNode(HubDriverNode, port=pty.path, **{"commands.min_interval_s": 0.0})
    listener = Listener([], name="fuzz_listener")
    try:
        publisher = listener.node.create_publisher(
            JointTrajectory, contract.TOPIC_HUB_TRAJECTORY.name,
            qos_profile(contract.TOPIC_HUB_TRAJECTORY))
        controller = driver.node.supervisor.controller
        assert controller is not None
        sent = []  # (driver's clock time, hub angle, trigger) per setpoint
        controller.on_setpoint = lambda t, goal, trigger: sent.append((t, goal, trigger))
        assert listener.call(SetBool, "hub/enable", SetBool.Request(data=True)).success
        deadline = time.monotonic() + 5
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        rng = random.Random(2)
        tracemalloc.start()

        def storm(count: int) -> None:
            for i in range(count):
                publisher.publish(_message(rng, huge=(i % 97 == 0)))
                if i % 10 == 0:
                    kind = rng.choice(["move", "stop", "enable", "enable", "reboot"])
                    if kind == "enable":
                        listener.call(SetBool, "hub/enable",
                                      SetBool.Request(data=rng.random() < 0.7))
                    elif kind == "reboot" and rng.random() < 0.2:
                        listener.call(Trigger, "hub/reboot", Trigger.Request())
                    else:
                        listener.call(Trigger, f"hub/{kind}", Trigger.Request())

        def settled() -> int:
            # the driver answers again: what is still queued for it is bounded by the
            # command QoS's depth, not by the storm's length
            listener.call(Trigger, "hub/stop", Trigger.Request(), timeout=60.0)
            return tracemalloc.get_traced_memory()[0]

        storm(200 * SCALE)
        first = settled()
        storm(200 * SCALE)
        second = settled()
        tracemalloc.stop()
        assert driver.state == "active"  # nothing crashed
        controller = driver.node.supervisor.controller
        assert controller is not None and controller.running
        # bounded: the second storm leaves no more behind than a few MB of the first
        assert second - first < 8e6, (first, second)
    finally:
        listener.close()
        driver.close()
        pty.close()
    table = servo.table
    limit = round(math.radians(90) / table.rad_per_pulse) + 1
    received = list(servo.log.goals)
    goals = [g for _, g in received]
    assert goals and all(-limit <= g <= limit for g in goals)
    # never faster than the velocity limit (2 rad/s) between two setpoints, over the time
    # between them on the driver's clock (a period at least; the servo's receipt times bunch
    # on a busy host, its send times do not): after a stall of the host the driver drops the
    # slots it missed, and the next setpoint is the curve where it is by then
    def allowed(dt: float) -> float:
        return 2.0 * max(dt, 0.004) * 1.02 + 2 * table.rad_per_pulse

    assert len(sent) > 100
    too_fast = [(k, ta, a, tb, b) for k, ((ta, a, _), (tb, b, _))
                in enumerate(itertools.pairwise(sent)) if abs(b - a) > allowed(tb - ta)]
    assert not too_fast, (too_fast[:5], len(sent))


def _chunks(rng: random.Random, total: int, valid: list[bytes]) -> tuple[list[bytes], int]:
    """Random bytes with the valid packets in between, cut at random places."""
    stream = bytearray()
    placed = 0
    while len(stream) < total:
        stream += rng.randbytes(rng.randrange(0, 300))
        if valid:
            stream += valid[placed % len(valid)]
            placed += 1
    cuts = sorted(rng.randrange(len(stream)) for _ in range(len(stream) // 500))
    pieces = [bytes(stream[a:b]) for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    return pieces, placed


def test_protocol2_reader_survives_random_bytes_and_finds_every_packet():
    rng = random.Random(3)
    packets = [status_packet(1, 0, rng.randbytes(rng.randrange(0, 40))) for _ in range(50)]
    pieces, placed = _chunks(rng, 1_000_000 * SCALE, packets)
    reader = PacketReader()
    found = 0
    for piece in pieces:
        found += sum(1 for p in reader.feed(piece) if p.servo_id == 1)
        assert len(reader._buffer) <= reader.MAX_LENGTH + 10
    # random bytes may themselves form a valid packet (rarely), never hide a real one for good
    assert found >= placed


def test_the_emulated_servo_answers_random_instructions_without_raising():
    rng = random.Random(4)
    servo = EmulatedServo()
    reader = PacketReader()
    for _ in range(3000 * SCALE):
        raw = instruction_packet(rng.choice([1, 0xFE, 7]), rng.randrange(256),
                                 rng.randbytes(rng.randrange(0, 30)))
        for packet in reader.feed(raw):
            reply = servo.handle(packet)
            assert reply is None or isinstance(reply, bytes)


def test_daq_frame_parser_survives_random_bytes_and_finds_every_frame():
    rng = random.Random(5)
    frames = [encode_frame(Frame(i, 1000 * i, (rng.randrange(65536), rng.randrange(65536)), 1,
                                 0)) for i in range(100)]
    pieces, placed = _chunks(rng, 1_000_000 * SCALE, frames)
    parser = FrameParser(2)
    found = 0
    for piece in pieces:
        found += sum(1 for _ in parser.feed(piece))
        assert len(parser._buffer) <= frame_size(2)
    assert found >= placed


def test_ild1402_decoder_survives_random_bytes():
    rng = random.Random(6)
    decoder = CodeDecoder()
    for _ in range(200 * SCALE):
        codes = decoder.feed(rng.randbytes(5000) + encode_code(rng.randrange(1 << 14)))
        assert all(0 <= c < 1 << 14 for c in codes)
