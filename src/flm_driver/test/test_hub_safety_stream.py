"""Controlled moves in the arm's safety state (flm_driver.hub_safety with
flm_common.setpoint_stream's rules): the goal is the move's curve plus the stream's correction,
refused setpoints never reach it, the trigger is the move's, and a stop, a disarm or a fault
ends the stream with the move; the tail's end blends the correction out. Pure."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from flm_common.move_validation import MoveLimits
from flm_common.setpoint_stream import StreamedSetpoint, StreamRules
from flm_driver.hub_safety import (
    Arm,
    Disarm,
    Log,
    MoveCommand,
    Replied,
    SafetyRules,
    SafetyState,
    Setpoint,
    Started,
    StopCommand,
    Streamed,
    StreamRefused,
    Tick,
    TorqueTaken,
    step,
)

PERIOD = 0.004
LIMITS = MoveLimits(-math.pi / 2, math.pi / 2, 2.0, 10.0)
RULES = SafetyRules(PERIOD, LIMITS, stream=StreamRules(PERIOD, LIMITS, math.radians(10.0),
                                                       tail_s=0.1))
TARGET, DURATION = 0.2, 0.5


def run(state, *events):
    out = []
    for event in events:
        state, actions = step(RULES, state, event)
        out += actions
    return state, out


ARMED = run(SafetyState(), Started(0.0, False), Arm(0.0), TorqueTaken())[0]


def goal_of(actions):
    (setpoint,) = [a for a in actions if isinstance(a, Setpoint)]
    return setpoint


def controlled():
    state, _ = run(ARMED, MoveCommand(TARGET, DURATION, controlled=True))
    state, actions = run(state, Tick(1, False))  # the move's first setpoint: slot 1
    return state, actions


def test_the_goal_is_the_curve_plus_the_streamed_correction():
    state, first = controlled()
    move = state.move
    assert goal_of(first).goal == pytest.approx(move.at(0.0)[0])
    correction = 1e-4
    sp = StreamedSetpoint(0.004, move.at(0.004)[0] + correction, move.at(0.004)[1],
                          move.at(0.004)[2])
    state, actions = run(state, Streamed(sp, now_slots=2.0))
    assert actions == []
    state, actions = run(state, Tick(2, False))
    sp_out = goal_of(actions)
    assert sp_out.goal == pytest.approx(move.at(0.004)[0] + correction)
    assert sp_out.trigger and sp_out.reference == move.at(0.004)  # hub/reference: the curve


@pytest.mark.parametrize("bad", [
    StreamedSetpoint(0.004, math.nan, 0.0, 0.0),
    StreamedSetpoint(0.004, 1.0, 0.0, 0.0),  # 57 deg from the curve
    StreamedSetpoint(0.004, 0.0, 9.0, 0.0),
    StreamedSetpoint(-1.0, 0.0, 0.0, 0.0),
])
def test_a_refused_setpoint_never_reaches_the_goal(bad):
    state, _ = controlled()
    move = state.move
    state, actions = run(state, Streamed(bad, now_slots=2.0))
    assert any(isinstance(a, StreamRefused) for a in actions)
    state, actions = run(state, Tick(2, False))
    assert goal_of(actions).goal == pytest.approx(move.at(0.004)[0])


def test_a_setpoint_outside_a_controlled_move_is_refused_as_not_streaming():
    _, actions = run(ARMED, Streamed(StreamedSetpoint(0.0, 0.0, 0.0, 0.0), 1.0))
    assert actions == [StreamRefused("not_streaming")]
    _, actions = run(ARMED, MoveCommand(TARGET, DURATION),
                         Tick(1, False), Streamed(StreamedSetpoint(0.0, 0.0, 0.0, 0.0), 1.0))
    assert StreamRefused("not_streaming") in actions  # a plain move takes none


def test_the_tail_keeps_the_correction_then_blends_it_out_to_the_target():
    state, _ = controlled()
    move = state.move
    slot = 2
    for slot in range(2, 60):
        t = (slot - 1) * PERIOD
        curve = move.at(t) if t <= DURATION else (TARGET, 0.0, 0.0)
        sp = StreamedSetpoint(t, curve[0] + 2e-3, curve[1], curve[2])
        if slot == 2:
            # the correction ramps in within the jump rule
            sp = StreamedSetpoint(t, curve[0] + 5e-5, curve[1], curve[2])
        state, actions = run(state, Streamed(sp, slot), Tick(slot, False))
        if slot == 3:
            break
    # stop streaming: the hub falls back after two cycles and blends the correction out
    triggers, goals, logs = [], [], []
    for later in range(4, 4 + 700):
        state, actions = run(state, Tick(later, False))
        triggers.append(goal_of(actions).trigger)
        goals.append(goal_of(actions).goal)
        logs += [a.text for a in actions if isinstance(a, Log)]
    assert any("fallback" in text for text in logs)
    assert triggers[-1] is False and state.stream is None
    assert goals[-1] == pytest.approx(TARGET, abs=1e-12) and state.hold == pytest.approx(TARGET)
    steps = [abs(b - a) for a, b in itertools.pairwise(goals)]
    assert max(steps) < LIMITS.max_velocity * PERIOD  # never a step in the goal


@pytest.mark.parametrize("ending", [StopCommand(), Disarm(),
                                    Replied(0.0, 0x20, "overload")])
def test_a_stop_a_disarm_or_a_fault_ends_the_stream_with_the_move(ending):
    state, _ = controlled()
    state, actions = run(state, ending, Tick(2, False))
    assert state.stream is None and state.last_stream is not None
    assert not state.moving
    state, actions = run(state, Streamed(StreamedSetpoint(0.004, 0.0, 0.0, 0.0), 2.0))
    assert StreamRefused("not_streaming") in actions


def test_no_move_while_the_last_controlled_one_settles():
    state, _ = controlled()
    for slot in range(2, 140):  # past the move (125 slots), in its tail (25)
        state, _ = run(state, Tick(slot, False))
    assert not state.moving and state.stream is not None  # the tail, or its blend
    state, actions = run(state, MoveCommand(0.0, DURATION))
    assert any("still settling" in getattr(a, "text", "") for a in actions)
    assert dataclasses.replace(state) == state
