"""flm emulate's rig in one process: the servo model fed goals as hub_driver sends them, the DAQ
read from its pseudo-terminal with the daq node's own parser and scaling (the nodes themselves:
tests/test_emulated_rig.py)."""

from __future__ import annotations

import math
import os
import select
import time

import numpy as np
import pytest

from flm_driver.resources import node_config, node_parameters
from flm_driver.trajectory import Move345
from flm_sensors.daq_frame import FrameParser
from flm_sim.emulated_rig import EmulatedRig, build_rig


@pytest.fixture
def rig():
    values = {node: node_parameters(node_config(package, node, None), f"/flm/{node}")
              for package, node in (("flm_driver", "hub_driver"), ("flm_sensors", "daq"),
                                    ("flm_sim", "twin"))}
    values["twin"]["cable_pairs"] = 0
    rig = build_rig(values["twin"], values["hub_driver"], values["daq"])
    rig.start()
    try:
        yield rig
    finally:
        rig.close()


def read_frames(rig: EmulatedRig, seconds: float, fd: int, parser: FrameParser) -> list:
    frames = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if select.select([fd], [], [], 0.05)[0]:
            frames.extend(parser.feed(os.read(fd, 65536)))
    return frames


def test_streamed_goals_drive_the_twin_and_the_daq_reads_its_deflection(rig):
    fd = os.open(rig.daq_path, os.O_RDWR | os.O_NOCTTY)
    try:
        settings = rig.wiring.daq
        parser = FrameParser(settings.serial_channels)
        before = read_frames(rig, 0.3, fd, parser)
        # hub_driver's stream: the 3-4-5 curve sampled every control period, each goal as the
        # servo hands it on once accepted
        move = Move345(0.0, math.radians(45.0), 0.5)
        period = rig.wiring.control_period_s
        start = time.monotonic()
        frames = []
        for i in range(math.ceil(move.duration / period) + 1):
            due = start + i * period
            time.sleep(max(0.0, due - time.monotonic()))
            angle = move.at(min(i * period, move.duration))[0] + rig.wiring.zero_rad
            rig.on_goal(time.monotonic(), round(angle / rig.table.rad_per_pulse))
            if select.select([fd], [], [], 0.0)[0]:
                frames.extend(parser.feed(os.read(fd, 65536)))
        frames += read_frames(rig, 0.3, fd, parser)
    finally:
        os.close(fd)
    pulses, _, _ = rig.servo_state(time.monotonic())
    assert pulses * rig.table.rad_per_pulse - rig.wiring.zero_rad == pytest.approx(
        math.radians(45.0), abs=math.radians(0.05))
    assert rig.goals == math.ceil(move.duration / period) + 1
    # every sample in sequence, one per DAQ period on the device clock
    seq = np.array([f.sequence for f in before + frames])
    assert np.all(np.diff(seq) == 1)
    tip = settings.scaling["tip"]
    baseline = tip.ranges(np.array([f.counts[settings.adc_channel["tip"]] for f in before]),
                          settings.adc)
    during = tip.ranges(np.array([f.counts[settings.adc_channel["tip"]] for f in frames]),
                        settings.adc)
    # the unstiffened link, swung 45 deg in 0.5 s: its tip deflects by millimetres
    assert np.ptp(baseline) < 1e-4
    assert np.abs(during - np.median(baseline)).max() > 5e-3
    # the twin's own thread kept it at the present, never ahead of it
    lag = rig.sim_time(time.monotonic()) - rig.engine.time
    assert 0.0 <= lag < 0.5
