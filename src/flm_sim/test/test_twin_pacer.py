"""The twin's pacing without DDS (flm_sim.twin.pacer) on a simulated clock: no message goes
out before its instant, none is lost, each topic in order, the autostart move comes once at its
time, and stop_after_s ends the run with the messages up to it."""

from __future__ import annotations

import math

import pytest

from flm_common import contract
from flm_common.clock import SimulatedClock
from flm_sim.physics.config import preset
from flm_sim.twin.core import TwinEngine, TwinSettings
from flm_sim.twin.messages import chunk_messages, initial_messages
from flm_sim.twin.pacer import TwinPacer


@pytest.mark.parametrize("speed", [1.0, 0.5, 0.0])
def test_messages_go_out_in_order_never_early_and_the_run_stops_after_stop_after(speed):
    clock = SimulatedClock()
    engine = TwinEngine(preset("nominal"), TwinSettings())
    starts: list[float] = []

    def autostart() -> None:
        starts.append(engine.time)
        engine.enable(True)
        engine.command_move(math.radians(2.0), 0.2, None)

    pacer = TwinPacer(engine, clock, speed,
                      lambda chunk: chunk_messages(chunk, 0, engine.model.cable_names),
                      initial_messages(), 0.05, 0.3, autostart)
    sent: list[tuple[float, str, float]] = []  # (clock time, topic, message instant)

    def publish(t: float, topic: str, msg: object) -> None:
        sent.append((clock.monotonic() - pacer.start, topic, t))

    turns = 0
    while True:
        if not pacer.step(publish):
            break
        turns += 1
        assert turns < 100_000
    assert len(starts) == 1 and abs(starts[0] - 0.05) < 0.01
    for topic in {topic for _, topic, _ in sent}:  # each topic in order
        instants = [t for _, name, t in sent if name == topic]
        assert instants == sorted(instants) and instants[-1] <= 0.3 + 1e-9
    if speed > 0.0:
        # never before its instant on the clock (at speed x real time)
        assert all(at >= t / speed - 1e-9 for at, _, t in sent)
        assert clock.monotonic() - pacer.start >= 0.3 / speed - 0.01
    joint = [t for _, topic, t in sent if topic == contract.TOPIC_JOINT_STATES.name]
    # every joint state of the 0.3 s, none twice
    assert len(joint) == len(set(joint)) and len(joint) >= 0.3 * 200
