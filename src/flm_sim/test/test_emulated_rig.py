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

from flm_common.realtime import ask_for_fifo
from flm_common.resources import node_config, node_parameters
from flm_common.trajectory import Move345
from flm_sensors.daq_frame import FrameParser
from flm_sim.emulation.rig import EXTRAPOLATE_S, EmulatedRig, build_rig


def default_rig() -> EmulatedRig:
    """flm emulate's rig from the nodes' default parameter files, the link without cables."""
    values = {node: node_parameters(node_config(package, node, None), f"/flm/{node}")
              for package, node in (("flm_driver", "hub_driver"), ("flm_sensors", "daq"),
                                    ("flm_sim", "twin"))}
    values["twin"]["cable_pairs"] = 0
    return build_rig(values["twin"], values["hub_driver"], values["daq"])


#: the measuring side's SCHED_FIFO priority (below the devices' 60)
MEASURING_PRIORITY = 50


@pytest.fixture
def rig():
    rig = default_rig()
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
    """Every DAQ frame in sequence: this test reads the device itself, so it is the measuring
    side of a load test and reads at SCHED_FIFO as the devices run (FLM_EMULATOR_PRIORITY):
    at the default scheduler beside make test-repeat LOAD=2 it fell behind the DAQ, whose
    device buffer then lost frames, as a real one does for a reader that late."""
    measuring = ask_for_fifo(MEASURING_PRIORITY)
    assert measuring.granted, measuring.text()
    try:
        streamed_goals_against_the_daq(rig)
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def streamed_goals_against_the_daq(rig: EmulatedRig) -> None:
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


def test_a_twin_held_up_holds_the_servos_readback_instead_of_running_it_off_at_its_rate():
    """The servo answers from the twin's last step, moved on at the hub's rate since; a twin
    held up for seconds (a starved host) must not read back an angle run off at that rate:
    past EXTRAPOLATE_S it holds (at 1.4 rad/s over 5 s the readback was 400 deg off)."""
    rig = default_rig()  # not started: its twin never advances
    rig._hub = (0.0, 0.0, 1.4, 0.0)  # mid-move at t = 0
    for held_s, ahead in ((0.004, 0.004), (5.0, EXTRAPOLATE_S)):
        pulses, _, _ = rig.servo_state(rig.t0 + held_s)
        angle = pulses * rig.table.rad_per_pulse - rig.wiring.zero_rad
        assert angle == pytest.approx(1.4 * ahead, abs=2 * rig.table.rad_per_pulse)


def test_a_zvd_shaped_move_from_hub_drivers_loop_leaves_under_a_tenth_of_the_residual():
    """move.shaper through hub_driver: its control loop (HubController on HubBus, the real SDK)
    streams a ZVD-shaped 45 deg / 1 s move, designed for the twin's first mode, to `flm
    emulate`'s H54, which hands each goal to the twin (no cables) as it does on the rig. All on
    one simulated clock: the twin advances to the loop's present at each cycle, so the run does
    not depend on the host. The tip laser shows less than a tenth of the residual vibration the
    twin gives the plain move (shape_study: 16 mm) in the second after the trigger falls."""
    from flm_common.clock import SimulatedClock
    from flm_common.input_shaper import ShaperSpec
    from flm_common.move_validation import MoveLimits
    from flm_driver.hub_bus import HubBus
    from flm_driver.hub_control import ControlSettings, HubController
    from flm_sim.design.shaping import shape_study
    from flm_sim.physics.modes import first_mode

    values = {node: node_parameters(node_config(package, node, None), f"/flm/{node}")
              for package, node in (("flm_driver", "hub_driver"), ("flm_sensors", "daq"),
                                    ("flm_sim", "twin"))}
    values["twin"]["cable_pairs"] = 0
    clock = SimulatedClock(start=0.0)
    rig = build_rig(values["twin"], values["hub_driver"], values["daq"], clock.monotonic)
    plain = shape_study(rig.engine.config).plain.residual_m
    hz, zeta = first_mode(rig.engine.config)
    t, tip = [], []

    def step(sample: object) -> None:
        chunk = rig.advance_to(clock.monotonic())
        if chunk is not None:
            t.extend(chunk.laser_t)
            tip.extend(chunk.laser[:, 0])

    rig.start(stepped=True)
    bus = HubBus(rig.servo_path, 1000000, rig.wiring.servo_id, clock=clock)
    try:
        bus.open()
        bus.configure()
        controller = HubController(
            bus, ControlSettings(1.0 / rig.wiring.control_period_s, rig.wiring.zero_rad),
            MoveLimits(math.radians(-90), math.radians(90), 2.0, 10.0), step,
            lambda level, text: None, clock)
        sent: list[tuple[float, float, bool]] = []
        controller.on_setpoint = lambda t, goal, trigger: sent.append((t, goal, trigger))
        controller.start(torque_on=True)
        try:
            deadline = time.monotonic() + 120.0
            while clock.monotonic() < 0.3:
                assert time.monotonic() < deadline and controller.running
                time.sleep(0.01)
            move = controller.command_move(math.radians(45.0), 1.0, ShaperSpec("zvd", hz, zeta))
            while clock.monotonic() < 0.3 + move.duration + 1.2:
                assert time.monotonic() < deadline and controller.running, controller.fault
                time.sleep(0.01)
        finally:
            controller.join()
    finally:
        bus.close()
        rig.close()
    t, tip = np.array(t), np.array(tip)
    rise = next(s for s, _, trig in sent if trig)
    fall = next(s for s, _, trig in sent if s > rise and not trig)
    # the trigger spans the shaped move: first to last setpoint
    assert fall - rise == pytest.approx(move.duration, abs=rig.wiring.control_period_s)
    y = tip - np.median(tip[t < rise])
    assert np.abs(y[(t > rise) & (t < fall)]).max() > 5e-3  # the move did swing the link
    residual = np.abs(y[(t > fall) & (t <= fall + 1.0)]).max()
    assert residual < 0.1 * plain, (residual, plain)
