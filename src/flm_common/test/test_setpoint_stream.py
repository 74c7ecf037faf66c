"""The stream's rules (flm_common.setpoint_stream): what a controlled move takes from
hub/setpoint_stream, what it refuses and counts, and the fall back. Pure; the blend-out's
limits are checked by finite differences of its own angle (numpy.gradient), not by its
formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flm_common.move_validation import MoveLimits
from flm_common.setpoint_stream import (
    JUMP_TOLERANCE_RAD,
    MIN_BLEND_S,
    StreamedSetpoint,
    StreamRules,
    StreamState,
    accept,
    blend_out,
    correction_at,
)
from flm_common.trajectory import Move345

LIMITS = MoveLimits(-math.pi / 2, math.pi / 2, 2.0, 10.0)
RULES = StreamRules(0.002, LIMITS, math.radians(10.0))
MOVE = Move345(0.0, math.radians(45.0), 1.0)


def setpoint(t: float, angle: float = 0.0, rate: float = 0.0, accel: float = 0.0
             ) -> StreamedSetpoint:
    """A setpoint at move time ``t``: the move's own curve plus a correction."""
    curve = MOVE.at(t)
    return StreamedSetpoint(t, curve[0] + angle, curve[1] + rate, curve[2] + accel)


def take(state: StreamState, sp: StreamedSetpoint, now: float
         ) -> tuple[StreamState, str | None]:
    return accept(RULES, state, sp, MOVE.at(sp.move_time), now)


def test_a_controllers_stream_is_taken_and_driven_as_its_quadratic():
    state = StreamState()
    for k in range(10):
        t = k * RULES.period_s
        state, reason = take(state, setpoint(t, 1e-5 * k, 5e-3, 0.0), t + 5e-4)
        assert reason is None
    state, driven, fell = correction_at(RULES, state, 10 * RULES.period_s)
    assert fell is None and state.accepted == 10
    # the last piece carried one period on: 9e-5 + 5e-3 * 0.002
    assert driven[0] == pytest.approx(9e-5 + 5e-3 * 0.002)


@pytest.mark.parametrize(("sp", "now", "reason"), [
    (StreamedSetpoint(0.1, math.nan, 0.0, 0.0), 0.1, "not_finite"),
    (StreamedSetpoint(0.1, 0.0, math.inf, 0.0), 0.1, "not_finite"),
    (setpoint(0.1), 0.1 + 4 * RULES.period_s, "stale"),
    (setpoint(0.1), 0.1 - 3 * RULES.period_s, "early"),
    (StreamedSetpoint(0.1, 2.0, 0.0, 0.0), 0.1, "angle_limit"),
    (setpoint(0.5, rate=3.0), 0.5, "velocity_limit"),
    (setpoint(0.5, accel=20.0), 0.5, "acceleration_limit"),
    (setpoint(0.1, angle=math.radians(11.0)), 0.1, "correction_bound"),
    (setpoint(0.1, angle=math.radians(5.0)), 0.1, "jump"),  # from no correction at once
    (setpoint(0.1, rate=0.5), 0.1, "jump"),
])
def test_hostile_setpoints_are_refused_counted_and_change_nothing(sp, now, reason):
    state = StreamState()
    new, why = take(state, sp, now)
    assert why == reason
    assert new.piece is None and new.accepted == 0
    assert new.refused_count(reason) == 1


def test_an_older_setpoint_than_the_one_in_force_is_stale():
    state, _ = take(StreamState(), setpoint(0.010), 0.010)
    state, why = take(state, setpoint(0.008), 0.010)
    assert why == "stale"


def test_the_controller_stopping_for_two_cycles_falls_back_and_blends_out():
    state = StreamState()
    state, _ = take(state, setpoint(0.100, 1e-5, 4e-3), 0.100)
    T = RULES.period_s
    state, _, fell = correction_at(RULES, state, 0.100 + T)  # the cycle that drives it
    assert fell is None
    state, _, fell = correction_at(RULES, state, 0.100 + 2 * T)  # one without a new one
    assert fell is None
    state, driven, fell = correction_at(RULES, state, 0.100 + 3 * T)  # two: stopped
    assert fell is not None and "stopped for 2 cycles" in fell
    assert state.fallback == fell and state.blend is not None
    # the blend starts where the correction was: no step in the goal
    assert driven[0] == pytest.approx(1e-5 + 4e-3 * 3 * T)
    # and what comes after is refused
    state, why = take(state, setpoint(0.108), 0.108)
    assert why == "after_fallback"
    _, end, _ = correction_at(RULES, state, state.blend.end + 0.01)
    assert end == (0.0, 0.0, 0.0)


def test_a_hub_held_up_counts_the_cycles_it_ran_not_the_time_it_lost():
    """hub_driver drops the slots a stalled cycle missed: 20 ms of them are one cycle, not a
    stopped controller."""
    state, _ = take(StreamState(), setpoint(0.100), 0.100)
    state, _, fell = correction_at(RULES, state, 0.102)
    state, _, fell = correction_at(RULES, state, 0.122)  # the next cycle, 20 ms later
    assert fell is None
    state, _ = take(state, setpoint(0.122), 0.122)
    state, _, fell = correction_at(RULES, state, 0.124)
    assert fell is None and state.accepted == 2


def test_no_first_setpoint_falls_back_after_the_first_wait():
    _, _, fell = correction_at(RULES, StreamState(), RULES.first_wait_s * 0.9)
    assert fell is None
    _, driven, fell = correction_at(RULES, StreamState(), RULES.first_wait_s * 1.1)
    assert fell is not None and "first" in fell and driven == (0.0, 0.0, 0.0)


@settings(max_examples=100, deadline=None)
@given(angle=st.floats(-math.radians(10), math.radians(10)),
       rate=st.floats(-0.9, 0.9))
def test_the_blend_out_keeps_half_the_limits_and_lands_at_rest(angle, rate):
    blend = blend_out(0.3, angle, rate, LIMITS)
    assert blend.duration >= MIN_BLEND_S
    t = np.linspace(blend.t, blend.end, 4001)
    a = np.array([blend.at(x)[0] for x in t])
    v = np.gradient(a, t)
    acc = np.gradient(v, t)
    assert a[0] == pytest.approx(angle, abs=1e-12)
    assert v[0] == pytest.approx(rate, abs=1e-3 + 1e-3 * abs(rate))
    assert abs(a[-1]) < 1e-9 and abs(v[-1]) < 1e-3
    assert np.abs(v).max() <= 0.5 * LIMITS.max_velocity + 1e-3
    assert np.abs(acc[5:-5]).max() <= 0.5 * LIMITS.max_acceleration * 1.01


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.02, 0.02), st.floats(-1.0, 1.0),
                          st.floats(-30.0, 30.0), st.floats(-0.01, 0.01),
                          st.booleans()), min_size=1, max_size=60))
def test_whatever_streams_the_driven_correction_stays_bounded_and_continuous(stream):
    """Any sequence of setpoints (garbage included), each arriving at its own time or not:
    the correction driven cycle by cycle never passes its bound and never moves by more in a
    period than the limits allow (the hub's goal cannot jump)."""
    state = StreamState()
    last = 0.0
    t = 0.0
    for angle, rate, accel, skew, arrives in stream:
        t += RULES.period_s
        if arrives:
            sp = StreamedSetpoint(t + skew, MOVE.at(t + skew)[0] + angle, rate, accel)
            state, _ = accept(RULES, state, sp, MOVE.at(sp.move_time), t)
        state, driven, _ = correction_at(RULES, state, t)
        assert abs(driven[0]) <= RULES.max_correction_rad + LIMITS.max_velocity * 0.03
        step = abs(driven[0] - last)
        assert step <= JUMP_TOLERANCE_RAD + LIMITS.max_velocity * RULES.period_s * 2 + 1e-9
        last = driven[0]
