"""The bus and the control loop through the real dynamixel-sdk against an emulated servo on a
pseudo-terminal: the streamed 3-4-5 curve, the trigger, and each fault's reaction.

The loop runs on a simulated clock (flm_common.clock): its schedule, and so every count and
instant asserted here, does not depend on how busy the host is. The test waits for conditions
(a simulated instant reached, a move ended) with deadlines in real time."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator

import pytest

from flm_common.clock import SimulatedClock
from flm_common.input_shaper import ShapedMove, ShaperSpec
from flm_common.move_validation import MoveLimits, MoveRejected
from flm_common.trajectory import Move345
from flm_driver.control_table import LEGACY_PRO_H54, PRO_PLUS_H54, ControlTable
from flm_driver.hub_bus import BusError, HubBus
from flm_driver.hub_control import ControlSettings, HubController, Sample
from flm_driver.servo_emulator import EmulatedServo, ServoPty

LIMITS = MoveLimits(math.radians(-90), math.radians(90), 2.0, 10.0)


#: how long a wait for a condition may take in real time on a loaded machine [s]
DEADLINE_S = 60.0


def wait_for(condition: Callable[[], bool], what: str, timeout: float = DEADLINE_S) -> None:
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.002)


class Rig:
    def __init__(self, table: ControlTable = LEGACY_PRO_H54, rate_hz: float = 250.0) -> None:
        self.clock = SimulatedClock()
        self.servo = EmulatedServo(table, clock=self.clock.monotonic)
        self.pty = ServoPty([self.servo])
        self.bus = HubBus(self.pty.path, 1000000, 1, clock=self.clock)
        self.bus.open()
        self.bus.configure()
        self.samples: list[Sample] = []
        self.events: list[tuple[str, str]] = []
        self.on_sample: Callable[[Sample], None] = lambda sample: None
        self.controller = HubController(self.bus, ControlSettings(rate_hz), LIMITS,
                                        self._sample,
                                        lambda level, text: self.events.append((level, text)),
                                        self.clock)
        #: every setpoint the loop sent: (send time, hub angle, trigger)
        self.sent: list[tuple[float, float, bool]] = []
        self.controller.on_setpoint = lambda t, goal, trigger: self.sent.append(
            (t, goal, trigger))

    def _sample(self, sample: Sample) -> None:
        self.samples.append(sample)
        self.on_sample(sample)

    def wait_idle(self) -> None:
        wait_for(lambda: not self.controller.moving, "the move to end")

    def run_for(self, seconds: float) -> None:
        """Let the loop run ``seconds`` of its (simulated) time."""
        end = self.clock.monotonic() + seconds
        wait_for(lambda: self.clock.monotonic() >= end or not self.controller.running,
                 f"{seconds} s of the loop's time")

    def finished_move(self) -> tuple[list[tuple[float, float, bool]], int, int]:
        """After the move: the loop stopped, every setpoint sent (time, hub angle, trigger),
        the index of the first with the trigger up, and of the one that lowered it."""
        self.wait_idle()
        self.controller.join()
        self.wait_goals_written()
        sent = list(self.sent)
        first = next(i for i, (_, _, trig) in enumerate(sent) if trig)
        last = max(i for i, (_, _, trig) in enumerate(sent) if trig) + 1
        return sent, first, last

    def wait_goals_written(self) -> None:
        """Every setpoint the loop sent has reached the emulator (+ the hold before torque on)."""
        wait_for(lambda: len(self.servo.log.goals) >= len(self.sent) + 1,
                 "the emulator to see every setpoint")

    def close(self) -> None:
        self.controller.join()
        self.bus.close()
        self.pty.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    r.controller.start(torque_on=True)
    yield r
    r.close()


def pulses(angle: float, table: ControlTable = LEGACY_PRO_H54) -> int:
    return round(angle / table.rad_per_pulse)


def trigger_window(servo: EmulatedServo) -> tuple[float, float]:
    # the loop ends the move in its safety state before the last setpoint (trigger low)
    # reaches the bus: a test that saw the move end may look before the fall is written
    wait_for(lambda: len(servo.log.ports) >= 2, "the trigger's fall on the bus")
    (rise_t, _, rise), (fall_t, _, fall) = servo.log.ports
    assert (rise, fall) == (1, 0)
    return rise_t, fall_t


@pytest.mark.parametrize("table", [LEGACY_PRO_H54, PRO_PLUS_H54])
def test_goals_follow_the_345_curve_and_the_trigger_spans_first_to_last_setpoint(
        table: ControlTable) -> None:
    rig = Rig(table)
    try:
        rig.controller.start(torque_on=True)
        rig.run_for(0.05)
        move = rig.controller.command_move(math.radians(45), 0.8)
        rig.wait_idle()
        rig.run_for(0.05)
        sent, first, last = rig.finished_move()
        goals = rig.servo.log.goals
        assert len(goals) == len(sent) + 1  # + the hold written before torque on
        # the curve sampled on the loop's schedule (every period), not at each wake-up
        period = rig.controller.period
        for i, (_, received) in enumerate(goals[1 + first:2 + last]):
            assert abs(received - pulses(move.at(i * period)[0], table)) <= 1
        # the trigger rose in the packet of the first setpoint and fell in that of the last
        rise_t, fall_t = trigger_window(rig.servo)
        assert rise_t == goals[1 + first][0] and goals[1 + first][1] == pulses(move.start, table)
        assert fall_t == goals[1 + last][0] and goals[1 + last][1] == pulses(move.target, table)
        assert last - first == math.ceil(move.duration / period - 1e-9)
        assert not rig.controller.moving and rig.controller.hold == move.target
        assert rig.controller.stats.dropped_slots == 0
    finally:
        rig.close()


@pytest.mark.parametrize("kind", ["zv", "zvd"])
def test_a_shaped_move_streams_the_shaped_curve_and_the_trigger_spans_all_of_it(
        kind: str) -> None:
    """move.shaper on hub_driver: the servo gets the 3-4-5 curve convolved with the shaper's
    impulses, sampled on the loop's schedule, and the trigger spans its first to last setpoint
    (the shaped move's whole duration)."""
    rig = Rig()
    try:
        rig.controller.start(torque_on=True)
        rig.run_for(0.05)
        move = rig.controller.command_move(math.radians(45), 0.8, ShaperSpec(kind, 2.15, 0.001))
        assert isinstance(move, ShapedMove)
        _, first, last = rig.finished_move()
        goals = rig.servo.log.goals
        period = rig.controller.period
        for i, (_, received) in enumerate(goals[1 + first:2 + last]):
            assert abs(received - pulses(move.at(i * period)[0])) <= 1
        assert last - first == math.ceil(move.duration / period - 1e-9)
        assert move.duration == pytest.approx(0.8 + move.shaper.delay)
        rise_t, fall_t = trigger_window(rig.servo)
        assert (rise_t, fall_t) == (goals[1 + first][0], goals[1 + last][0])
        assert goals[1 + last][1] == pulses(math.radians(45))
    finally:
        rig.close()


@pytest.mark.parametrize("stall_periods", [1.5, 5.5, 40.5])
def test_a_late_cycle_drops_its_slots_and_the_move_still_ends_on_time(
        stall_periods: float) -> None:
    """A stall of the PC in the middle of a move (injected on the simulated clock after the
    20th setpoint) drops the slots it covered; every later setpoint is the curve at its own slot,
    and the last one, which lowers the trigger, goes out at the move's scheduled end."""
    rig = Rig()
    period = rig.controller.period
    try:
        rig.controller.start(torque_on=True)
        rig.run_for(0.05)
        during = [0]

        def stall_once(sample: Sample) -> None:
            if sample.trigger:
                during[0] += 1
                if during[0] == 20:
                    rig.clock.advance(stall_periods * period)

        rig.on_sample = stall_once
        move = rig.controller.command_move(math.radians(45), 0.8)
        sent, first, last = rig.finished_move()
        t0 = sent[first][0]
        slots = round(move.duration / period + 0.5 - 1e-9)  # the first slot at or past the end
        dropped = math.floor(stall_periods - 1.0) if stall_periods > 2.0 else 0
        assert rig.controller.stats.dropped_slots == dropped
        assert last - first == slots - dropped
        # each setpoint is the curve at its own slot of the grid: nothing shifted
        goals = rig.servo.log.goals
        for i in range(first, last + 1):
            slot = math.floor((sent[i][0] - t0) / period + 1e-6)
            assert goals[1 + i][1] == pulses(move.at(slot * period)[0])
        # on time: the falling edge's packet left at the scheduled end, not a stall later
        assert sent[last][0] == pytest.approx(t0 + slots * period, abs=1e-9)
        assert not sent[last][2] and goals[1 + last][1] == pulses(move.target)
        rise_t, fall_t = trigger_window(rig.servo)
        assert rise_t == goals[1 + first][0] and fall_t == goals[1 + last][0]
    finally:
        rig.close()


def test_a_move_asked_for_during_a_stall_starts_on_the_next_slot_on_time() -> None:
    """The cycle that would start the move comes 0.7 periods late: the move (and the trigger's
    rise) waits for the next slot, which is on time, instead of starting late."""
    rig = Rig()
    period = rig.controller.period
    try:
        rig.controller.start(torque_on=True)
        rig.run_for(0.05)
        asked = []

        def stall_then_ask(sample: Sample) -> None:
            if not asked:
                asked.append(rig.controller.command_move(math.radians(10), 0.4))
                rig.clock.advance(1.7 * period)

        rig.on_sample = stall_then_ask
        wait_for(lambda: bool(asked), "the move to be asked for")
        sent, first, last = rig.finished_move()
        # the late cycle held; the rise went out on the next slot, exactly on the grid
        late = sent[first - 1][0]
        assert not sent[first - 1][2]
        assert sent[first][0] - late == pytest.approx(0.3 * period, abs=1e-9)
        assert last - first == 100  # 0.4 s of 4 ms slots, none dropped
        assert sent[last][0] - sent[first][0] == pytest.approx(0.4, abs=1e-9)
    finally:
        rig.close()


def test_samples_carry_the_servo_state_in_si_units(rig: Rig) -> None:
    rig.controller.command_move(math.radians(10), 0.4)
    rig.wait_idle()
    rig.run_for(0.05)
    last = rig.samples[-1]
    assert last.position == pytest.approx(math.radians(10), abs=2 * LEGACY_PRO_H54.rad_per_pulse)
    assert any(s.reference is not None for s in rig.samples)
    assert max(abs(s.velocity) for s in rig.samples) == pytest.approx(
        1.875 * math.radians(10) / 0.4, rel=0.3)


@pytest.mark.parametrize(("target", "duration", "match"), [
    (math.radians(120), 1.0, "outside the position limits"),
    (math.radians(45), 0.2, "exceeds the velocity limit"),
    (math.nan, 1.0, "not finite"),
    (math.radians(10), 0.0, "duration must be > 0"),
])
def test_bad_moves_are_rejected_and_nothing_is_sent(rig: Rig, target: float, duration: float,
                                                     match: str) -> None:
    with pytest.raises(MoveRejected, match=match):
        rig.controller.command_move(target, duration)
    rig.run_for(0.05)
    assert {g for _, g in rig.servo.log.goals} == {0}
    assert rig.servo.log.ports == []


def test_a_move_while_moving_is_rejected(rig: Rig) -> None:
    rig.controller.command_move(math.radians(20), 0.5)
    with pytest.raises(MoveRejected, match="already running"):
        rig.controller.command_move(math.radians(30), 0.5)


def test_no_move_without_torque() -> None:
    rig = Rig()
    try:
        rig.controller.start(torque_on=False)
        with pytest.raises(MoveRejected, match="torque is off"):
            rig.controller.command_move(math.radians(20), 0.5)
    finally:
        rig.close()


def test_stop_aborts_at_once_holds_and_lowers_the_trigger(rig: Rig) -> None:
    stop_at = rig.clock.monotonic() + 0.3
    rig.on_sample = lambda sample: sample.t >= stop_at and rig.controller.stop()
    rig.controller.command_move(math.radians(45), 1.0)
    rig.wait_idle()
    rig.run_for(0.05)
    rise_t, fall_t = trigger_window(rig.servo)
    # the stop takes effect at the next cycle: one period after it was asked
    assert fall_t - rise_t == pytest.approx(0.3, abs=2.5 * rig.controller.period)
    held = rig.servo.log.goals[-1][1]
    assert 0 < held < pulses(math.radians(45))
    assert rig.controller.fault is None


def test_a_dropped_reply_is_retried_and_counted(rig: Rig) -> None:
    rig.servo.faults.drop_replies = 1
    rig.controller.command_move(math.radians(20), 0.6)
    rig.wait_idle()
    # a pseudo-terminal on a busy VM may miss a timeout by itself too (at least the one), and
    # on a host loaded past its cores a cycle may lose its retry as well: the injected drop is
    # recovered by its retry, and no lost reply faults the arm
    stats = rig.controller.stats
    assert stats.read_failures >= 1
    assert 1 <= stats.retries_recovered <= stats.read_failures
    assert rig.controller.fault is None
    assert trigger_window(rig.servo)


@pytest.mark.parametrize("step", ["start", "arm"])
def test_arming_survives_two_lost_replies_in_a_row(step: str) -> None:
    """Off the control cycle, the state read before torque on is a set-up transaction, tried
    as the bus's others are (bus.setup_attempts: a starved emulated servo on a busy CI machine
    once missed two, and hub/enable was rejected with 'There is no status packet!').
    The cycle itself still tries twice (test_several_lost_cycles_...)."""
    rig = Rig()
    try:
        rig.servo.faults.drop_replies = 2
        if step == "start":
            rig.controller.start(torque_on=True)
        else:
            rig.controller.arm(True)
        assert rig.controller.enabled and rig.servo.torque_on
        # the two dropped, and any a starved emulator (a host loaded past its cores) adds
        assert rig.controller.stats.read_failures >= 2
        assert rig.controller.stats.retries_recovered >= 1
    finally:
        rig.close()


def test_bad_crc_replies_count_as_lost(rig: Rig) -> None:
    rig.servo.faults.bad_crc_replies = 1
    rig.run_for(0.1)
    stats = rig.controller.stats
    assert stats.read_failures >= 1 and stats.retries_recovered == stats.read_failures
    assert rig.controller.fault is None


@pytest.mark.fault_drill
def test_a_few_missed_replies_of_a_busy_pc_do_not_abort_a_move(rig: Rig) -> None:
    """3 cycles in a row without a reply (12 ms at 250 Hz) aborted a move on
    a loaded PC; the abort now also needs min_silence_s (50 ms) of silence."""
    rig.controller.command_move(math.radians(45), 1.0)
    rig.run_for(0.2)
    rig.servo.faults.drop_replies = 8  # 4 cycles, each with its retry: 16 ms
    rig.wait_idle()
    assert rig.controller.fault is None and rig.controller.state.aborted_moves == 0
    assert rig.controller.stats.read_failures >= 4  # the 4 cycles, counted


def test_several_lost_cycles_abort_the_move_and_latch_a_fault(rig: Rig) -> None:
    rig.controller.command_move(math.radians(45), 1.0)
    rig.run_for(0.2)
    rig.servo.faults.drop_replies = 40  # 20 cycles, each with its retry: 80 ms of silence
    rig.wait_idle()
    assert "in a row without a reply" in (rig.controller.fault or "")
    assert not rig.controller.moving
    # trigger low: the hold packet that lowers it reaches the emulator a moment later
    wait_for(lambda: rig.servo.log.ports[-1][2] == 0, "the trigger to fall")
    assert rig.controller.state.aborted_moves == 1
    with pytest.raises(MoveRejected, match="fault"):
        rig.controller.command_move(0.0, 1.0)


def test_a_hardware_error_stops_the_move_and_reboot_clears_it(rig: Rig) -> None:
    rig.controller.command_move(math.radians(45), 1.0)
    rig.run_for(0.2)
    with rig.pty.locked():
        rig.servo.raise_hardware_error(0x20)
    rig.wait_idle()
    rig.run_for(0.01)
    assert "overload" in (rig.controller.fault or "")
    assert not rig.controller.moving and not rig.controller.enabled
    wait_for(lambda: rig.servo.log.ports[-1][2] == 0, "the trigger to fall")
    # the way back: reboot, configure, clear, torque on
    rig.controller.join()
    rig.bus.reboot()
    rig.bus.configure()
    rig.controller.rebooted()
    rig.controller.start(torque_on=True)
    rig.controller.command_move(math.radians(5), 0.3)
    rig.wait_idle()
    assert rig.controller.fault is None and rig.servo.log.reboots >= 1


@pytest.mark.parametrize(("bits", "shutdown", "what"), [
    (0x20, True, "overload"),  # in the Shutdown mask: the servo turns its torque off
    (0x01, False, "input voltage"),  # outside it: the servo keeps its torque on
])
@pytest.mark.fault_drill
def test_after_a_hardware_error_torque_is_off_as_the_servo_reports_it(
        rig: Rig, bits: int, shutdown: bool, what: str) -> None:
    """for an error outside the Shutdown mask the servo kept torque on while
    the node said it had turned it off. The driver turns it off and reads it back."""
    rig.controller.command_move(math.radians(45), 1.0)
    rig.run_for(0.2)
    assert rig.controller.torque_on is True
    with rig.pty.locked():
        rig.servo.raise_hardware_error(bits, shutdown=shutdown)
    rig.wait_idle()
    rig.run_for(0.01)
    fault = rig.controller.fault or ""
    assert what in fault and "torque off (read back)" in fault
    assert not rig.servo.torque_on and rig.controller.torque_on is False


@pytest.mark.fault_drill
def test_after_a_communication_loss_torque_is_turned_off_once_the_servo_answers(
        rig: Rig) -> None:
    """after a communication-loss abort torque stayed on while diagnostics
    said False. It is unknown while the servo is silent, turned off when it answers again."""
    rig.controller.command_move(math.radians(45), 1.0)
    rig.run_for(0.2)
    rig.servo.faults.drop_replies = 40  # 20 cycles, each with its retry: 80 ms of silence
    wait_for(lambda: rig.controller.fault is not None, "the abort")
    wait_for(lambda: any("answers again" in text for _, text in rig.events), "the reply")
    assert ("warning", "the servo answers again: torque turned off (read back)") in rig.events
    assert not rig.servo.torque_on and rig.controller.torque_on is False


def test_an_unplugged_adapter_ends_the_loop_with_a_fault_not_a_crash(rig: Rig) -> None:
    rig.controller.command_move(math.radians(45), 1.0)
    rig.run_for(0.2)
    rig.pty.unplug()
    wait_for(lambda: not rig.controller.running, "the loop to end")
    assert "bus failed" in (rig.controller.fault or "")
    assert rig.events and rig.events[-1][0] == "error"


def test_a_servo_that_does_not_answer_is_a_clear_error() -> None:
    servo = EmulatedServo(servo_id=7)
    with ServoPty([servo]) as pty:
        bus = HubBus(pty.path, 1000000, 1)
        with pytest.raises(BusError, match="no servo answers with id 1"):
            bus.open()


def test_set_up_outlasts_a_starved_servo_missing_ten_replies() -> None:
    """Set-up transactions keep trying for SETUP_PATIENCE_S of the SDK's timeouts, not three
    tries (12 ms on a pseudo-terminal: an emulated servo starved on a busy CI machine once
    missed them all and configure failed with 'no servo answers')."""
    servo = EmulatedServo()
    with ServoPty([servo]) as pty:
        bus = HubBus(pty.path, 1000000, 1)
        servo.faults.drop_replies = 10
        try:
            bus.open()
            bus.configure()
            assert servo.faults.drop_replies == 0
            assert bus.setup_attempts > 10
        finally:
            bus.close()


def test_the_wrong_model_parameter_is_refused() -> None:
    with ServoPty([EmulatedServo(PRO_PLUS_H54)]) as pty:
        bus = HubBus(pty.path, 1000000, 1, model="legacy_pro")
        with pytest.raises(BusError, match="reports model 2010"):
            bus.open()


def test_configure_sets_position_mode_the_trigger_output_and_the_indirect_map() -> None:
    servo = EmulatedServo()
    servo._put("operating_mode", 1)
    with ServoPty([servo]) as pty:
        bus = HubBus(pty.path, 1000000, 1, trigger_port=3)
        bus.open()
        bus.configure()
        assert servo.get("operating_mode") == 3
        assert servo.memory[LEGACY_PRO_H54.external_port_mode(3).address] == 1
        assert servo.port_level(3) == 0
        bus.set_torque(True)
        with pytest.raises(BusError, match="not available to target address"):
            bus.write_item("operating_mode", 3)  # EEPROM is locked while torque is on
        bus.configure()  # which is why configure turns torque off first
        assert not servo.torque_on
        bus.close()


def test_a_move_is_validated_from_the_held_angle(rig: Rig) -> None:
    move = rig.controller.command_move(math.radians(30), 1.0)
    assert move == Move345.to_target(0.0, math.radians(30), 1.0)


def test_a_reply_that_comes_after_its_timeout_never_passes_for_the_next_ones() -> None:
    """The real SDK against the emulated H54: a sync read whose reply the servo sends after
    the read has timed out, then at once a set-up read of the input voltage. The late 12-byte
    status reaches the port during the voltage read; the SDK alone would take its first two
    bytes for the voltage (0 V was read so under load); held to the length it asked for, the
    read tries again and gets the servo's 24.0 V."""
    servo = EmulatedServo()
    with ServoPty([servo]) as pty:
        bus = HubBus(pty.path, 1000000, 1)
        try:
            bus.open()
            bus.configure()
            servo.faults.stall_s = 5 * bus.read_timeout_ms / 1000.0  # well after the timeout
            with pytest.raises(BusError):
                bus.receive()
            servo.faults.stall_s = 0.0
            assert bus.health()["input_voltage_v"] == pytest.approx(24.0)
        finally:
            bus.close()
