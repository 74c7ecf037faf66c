"""The arm's safety state (flm_driver.hub_safety) against a model of the servo, over every order
of events hypothesis can find (its stateful testing: random sequences of rules, shrunk to the
shortest that breaks an invariant).

The servo model is the other side: what the H54 does with the actions (Torque Enable written or
refused, a reply lost with the write landed or not, a hardware error that turns torque off by
itself or keeps it on, a reboot that clears it), as docs/sources.md section 2 describes the
control table. What must hold after every event:
- the state never says torque off while the servo's torque is on;
- disarmed, no move runs and every setpoint is the hold with the trigger low, the hold being an
  angle the hub was read at or was last sent to (never a move's reference);
- armed means no fault and torque on as the servo took it;
- a fault on a servo that answers and obeys leaves its torque off;
- the trigger the servo holds is high only while a move runs.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, settings
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from flm_common.move_validation import MoveLimits
from flm_driver.hub_safety import (
    Action,
    Arm,
    Disarm,
    Event,
    Exit,
    Log,
    MoveCommand,
    MoveEnded,
    Rebooted,
    Refused,
    Replied,
    ReplyLost,
    SafetyRules,
    SafetyState,
    Setpoint,
    Started,
    StopCommand,
    Tick,
    TorqueOff,
    TorqueOn,
    TorqueOnFailed,
    TorqueReport,
    TorqueTaken,
    Unplugged,
    step,
)

PERIOD = 0.004
# limits wide enough that most of hypothesis's short moves run to their end
RULES = SafetyRules(PERIOD, MoveLimits(-1.5, 1.5, 100.0, 1e5), max_consecutive_failures=3,
                    min_silence_s=0.01)


@dataclass
class ServoModel:
    """What the H54 does with what it is sent. ``answering``: replies come back;
    ``writes_land``: a write takes effect even when its reply is lost; ``refuses_off``: a
    latched error that refuses the Torque Enable write (the driver must then say it is on)."""

    torque: bool = False
    goal: float = 0.0
    trigger: bool = False
    position: float = 0.0
    error: int = 0
    answering: bool = True
    writes_land: bool = False
    refuses_off: bool = False
    #: transactions until one reply is lost on the wire (its write landed); -1: none
    drop_in: int = -1

    def lands(self) -> bool:
        return self.answering or self.writes_land

    def answers(self) -> bool:
        """Whether this transaction's reply comes back."""
        if self.drop_in >= 0:
            self.drop_in -= 1
            if self.drop_in < 0:
                return False
        return self.answering

    def write_goal(self, goal: float, trigger: bool) -> None:
        self.goal, self.trigger = goal, trigger
        if self.torque:
            self.position = goal  # a position-controlled servo, in one cycle


class NoReply(Exception):
    pass


class SafetyMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.servo = ServoModel()
        self.state = SafetyState()
        self.slot = 0
        self.now = 0.0
        self.last_setpoint = Setpoint(0.0, False)
        self.feed(Started(self.servo.position, self.servo.torque))

    # -- the executor: the actions carried out on the model, as HubController does on the bus
    def feed(self, event: Event) -> list[Action]:
        before = self.state
        self.state, actions = step(RULES, before, event)
        self.check_setpoints(before, event, actions)
        return self.carry_out(actions)

    def carry_out(self, actions: tuple[Action, ...]) -> list[Action]:
        rest: list[Action] = []
        servo = self.servo
        for action in actions:
            if isinstance(action, Setpoint):
                self.last_setpoint = action
                if servo.lands():
                    servo.write_goal(action.goal, action.trigger)
                if not servo.answers() and not action.quiet:
                    raise NoReply
            elif isinstance(action, TorqueOn):
                if servo.lands() and not servo.error:
                    servo.torque = True
                if not servo.answers() or servo.error:
                    rest += self.feed(TorqueOnFailed("no reply"))
                else:
                    rest += self.feed(TorqueTaken())
            elif isinstance(action, TorqueOff):
                if servo.lands() and not servo.refuses_off:
                    servo.torque = False
                rest += self.feed(TorqueReport(servo.torque if servo.answers() else None,
                                               action.reason))
            else:
                rest.append(action)
        return rest

    def check_setpoints(self, before: SafetyState, event: Event,
                        actions: tuple[Action, ...]) -> None:
        after = self.state
        for action in actions:
            if not isinstance(action, Setpoint):
                continue
            if action.trigger:
                assert after.armed and after.move is not None, "trigger high without a move"
            if not after.armed:
                assert not action.trigger and action.reference is None
                assert action.goal == after.hold
                read = {before.hold, before.position, before.last_goal, after.position}
                assert after.hold in read, "a new target while disarmed"

    # -- the rules: events in any order --------------------------------------------------------
    @rule(cycles=st.integers(1, 16), late=st.booleans())
    def run_cycles(self, cycles: int, late: bool) -> None:
        """A few control cycles, the first of them late if ``late``."""
        for k in range(cycles):
            self.cycle(late and k == 0)

    def cycle(self, late: bool) -> None:
        """A control cycle: the tick's setpoint, then the read."""
        self.slot += 1
        self.now += PERIOD
        try:
            self.feed(Tick(self.slot, late))
            last = self.last_setpoint
            if last.reference is not None and not last.trigger:
                assert self.state.move is None, "a move outlived its last setpoint"
            if not self.servo.answers():
                raise NoReply
        except NoReply:
            self.feed(ReplyLost(self.now, "no reply"))
            return
        # the trigger the servo holds now is what this tick sent
        assert not self.servo.trigger or self.state.move is not None
        error = self.servo.error
        new_fault = self.state.fault is None
        self.feed(Replied(self.servo.position, error, f"error {error:#x}" if error else "",
                          self.now))
        if error and new_fault and not self.servo.refuses_off:
            assert not self.servo.torque, "a fault left torque on a servo that obeys"
        if not self.state.armed:
            assert self.state.hold == self.servo.position, "disarmed, the hold follows the hub"
        for check in (self.the_state_never_says_off_while_torque_is_on,
                      self.no_move_while_disarmed, self.armed_is_torque_on_without_a_fault,
                      self.a_fault_is_disarmed):
            check()

    @rule()
    def arm(self) -> None:
        if not self.servo.answers():  # the executor reads the hub first; no reply: refused
            return
        try:
            self.feed(Arm(self.servo.position))
        except NoReply:  # the hold did not reach the servo: refused, torque not written
            assert not self.state.armed

    @rule()
    def disarm(self) -> None:
        self.feed(Disarm())

    @rule(delta=st.one_of(st.floats(-0.2, 0.2), st.floats(-4.0, 4.0)),
          duration=st.floats(0.001, 0.06))
    def move(self, delta: float, duration: float) -> None:
        answers = self.feed(MoveCommand(self.state.hold + delta, duration))
        accepted = [a for a in answers if isinstance(a, MoveEnded)]
        refused = [a for a in answers if isinstance(a, Refused)]
        assert len(accepted) + len(refused) == 1, "a command gets one answer"
        if accepted:
            assert self.state.armed and self.state.fault is None

    @rule(delta=st.floats(-0.2, 0.2), duration=st.floats(0.004, 0.06),
          cycles=st.integers(0, 20))
    def arm_move_and_run(self, delta: float, duration: float, cycles: int) -> None:
        """What a user does most: arm, move, and let the loop run (events may cut in)."""
        self.arm()
        self.move(delta, duration)
        self.run_cycles(cycles, late=False)

    @rule()
    def stop(self) -> None:
        self.feed(StopCommand())

    @rule(bits=st.sampled_from([0x01, 0x04, 0x20]), shuts_down=st.booleans())
    def hardware_error(self, bits: int, shuts_down: bool) -> None:
        """The servo latches an error, seen at the next cycle's read."""
        self.servo.error = bits
        if shuts_down:  # in the Shutdown mask: the servo turns its own torque off
            self.servo.torque = False
        self.cycle(late=False)

    @rule(answering=st.booleans(), writes_land=st.booleans())
    def link(self, answering: bool, writes_land: bool) -> None:
        self.servo.answering, self.servo.writes_land = answering, writes_land

    @rule(after=st.integers(0, 2))
    def lose_a_reply(self, after: int) -> None:
        """One reply lost on the wire ``after`` transactions from now (its write landed)."""
        self.servo.drop_in = after

    @rule(refuses=st.booleans())
    def refuses_torque_off(self, refuses: bool) -> None:
        self.servo.refuses_off = refuses

    @rule()
    def reboot(self) -> None:
        """hub/reboot: the loop stopped, the servo rebooted (error cleared, torque off) and
        configured, the loop started again."""
        if not self.servo.answering:
            return  # the reboot fails; nothing changes
        self.servo.error, self.servo.torque, self.servo.refuses_off = 0, False, False
        self.feed(Rebooted(self.servo.torque))
        self.start_again()

    @rule(torque_off=st.booleans())
    def deactivate_and_activate(self, torque_off: bool) -> None:
        self.feed(Exit(torque_off))
        if self.servo.answering:
            self.start_again()

    @precondition(lambda self: self.servo.answering)
    @rule()
    def unplugged_and_reconfigured(self) -> None:
        """The adapter lost: the loop ends; a new configure starts a fresh state."""
        self.feed(Unplugged("gone"))
        assert not self.state.armed and self.state.torque is None
        self.state = SafetyState()
        self.start_again()

    def start_again(self) -> None:
        with contextlib.suppress(NoReply):
            self.feed(Started(self.servo.position, self.servo.torque))

    # -- what must hold after every rule ---------------------------------------------------
    @invariant()
    def the_state_never_says_off_while_torque_is_on(self) -> None:
        if self.state.torque is False:
            assert not self.servo.torque

    @invariant()
    def no_move_while_disarmed(self) -> None:
        if not self.state.armed:
            assert self.state.move is None and not self.state.abort

    @invariant()
    def armed_is_torque_on_without_a_fault(self) -> None:
        if self.state.armed:
            assert self.state.fault is None and self.state.torque is True

    @invariant()
    def a_fault_is_disarmed(self) -> None:
        if self.state.fault is not None:
            assert not self.state.armed and self.state.move is None


SafetyMachine.TestCase.settings = settings(
    max_examples=300, stateful_step_count=60, deadline=None, derandomize=True, database=None,
    suppress_health_check=[HealthCheck.too_slow])
test_the_safety_state_against_a_servo_model = SafetyMachine.TestCase


# -- the cases the drills name, spelled out ---------------------------------------------------
def run(state: SafetyState, *events: Event) -> tuple[SafetyState, list[Action]]:
    out: list[Action] = []
    for event in events:
        state, actions = step(RULES, state, event)
        out += actions
    return state, out


ARMED = run(SafetyState(), Started(0.0, False), Arm(0.0), TorqueTaken())[0]


def test_a_move_runs_on_the_grid_and_lowers_the_trigger_with_its_last_setpoint() -> None:
    state, _ = run(ARMED, MoveCommand(0.1, 10 * PERIOD))
    triggers = []
    for slot in range(1, 14):
        state, actions = step(RULES, state, Tick(slot, late=False))
        (setpoint,) = actions
        assert isinstance(setpoint, Setpoint)
        triggers.append(setpoint.trigger)
    assert triggers == [True] * 10 + [False] * 3
    assert state.hold == 0.1 and not state.moving


def test_a_late_first_cycle_starts_the_move_on_the_next_slot() -> None:
    state, _ = run(ARMED, MoveCommand(0.1, 10 * PERIOD))
    state, (held,) = step(RULES, state, Tick(1, late=True))
    assert isinstance(held, Setpoint) and not held.trigger and state.move_slot is None
    state, (first,) = step(RULES, state, Tick(2, late=False))
    assert isinstance(first, Setpoint) and first.trigger and state.move_slot == 2


@pytest.mark.parametrize("event", [Disarm(), Replied(0.0, 0x20, "overload"),
                                   ReplyLost(1.0, "x"), Unplugged("x"), Exit(True)])
def test_every_way_out_of_a_move_ends_it_and_disarms(event: Event) -> None:
    state, _ = run(ARMED, MoveCommand(0.5, 0.1), Tick(1, False))
    if isinstance(event, ReplyLost):  # three cycles in a row, 10 ms of silence
        state, _ = run(state, ReplyLost(0.0, "x"), ReplyLost(0.005, "x"))
    state, actions = step(RULES, state, event)
    assert not state.armed and state.move is None
    assert any(isinstance(a, TorqueOff) for a in actions) or state.torque_off_pending


def test_a_fault_is_refused_until_rebooted() -> None:
    state, _ = run(ARMED, Replied(0.0, 0x20, "overload"), TorqueReport(False, "fault"))
    assert state.fault == "overload: torque off (read back); call hub/reboot"
    _, refused = run(state, Arm(0.0))
    assert refused == [Refused(f"rejected: the driver is in fault ({state.fault}); call "
                               "hub/reboot")]
    state, _ = run(state, Rebooted(False), Started(0.0, False), Arm(0.0), TorqueTaken())
    assert state.armed and state.fault is None


def test_a_servo_that_keeps_its_torque_is_reported_on() -> None:
    state, actions = run(ARMED, Disarm(), TorqueReport(True, "disarm"))
    assert state.torque is True and not state.armed
    assert any(isinstance(a, Log) and "Torque Enable reads on" in a.text for a in actions)


def test_silence_turns_torque_off_when_the_servo_answers_again() -> None:
    state, _ = run(ARMED, ReplyLost(0.0, "x"), ReplyLost(0.01, "x"), ReplyLost(0.02, "x"))
    assert state.fault is not None and state.torque is None and state.torque_off_pending
    state, actions = step(RULES, state, Replied(0.1, 0))
    assert TorqueOff("answers_again") in actions
    state, logs = step(RULES, state, TorqueReport(False, "answers_again"))
    assert state.torque is False and not state.torque_off_pending
    assert logs == (Log("warning", "the servo answers again: torque turned off (read back)"),)


def test_disarmed_the_hold_follows_the_hub() -> None:
    state, _ = run(SafetyState(), Started(0.0, False), Replied(0.3, 0))
    assert state.hold == 0.3
    state, actions = step(RULES, state, Tick(1, False))
    assert actions == (Setpoint(0.3, False),)
    assert math.isclose(run(state, Arm(0.31))[0].hold, 0.31)
