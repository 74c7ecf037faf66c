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
    brake_distance,
    carried,
    correction_at,
    hold_s,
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
    assert blend.return_s >= MIN_BLEND_S
    t = np.linspace(blend.t, blend.end, 8001)
    a = np.array([blend.at(x)[0] for x in t])
    v = np.gradient(a, t)
    acc = np.gradient(v, t)
    assert a[0] == pytest.approx(angle, abs=1e-12)
    assert v[0] == pytest.approx(rate, abs=1e-3 + 1e-3 * abs(rate))
    assert abs(a[-1]) < 1e-9 and abs(v[-1]) < 1e-3
    # the rate only falls from where it was; the acceleration within half the limit
    assert np.abs(v).max() <= max(abs(rate), 0.5 * LIMITS.max_velocity) + 1e-3
    assert np.abs(acc[5:-5]).max() <= 0.5 * LIMITS.max_acceleration * 1.01
    # never further out than its own peak: the brake's stop, or where it started
    assert np.abs(a).max() <= blend.peak + 1e-12
    assert blend.peak == pytest.approx(max(abs(angle), abs(angle + brake_distance(rate,
                                                                                  LIMITS))))


def test_a_moving_correction_is_braked_before_it_goes_back():
    """A fall back from 9 deg moving outwards at 0.2 rad/s: a single 2 s quintic from there
    (flm's first blend) drove 12.3 deg, past the 10 deg bound; the brake stops it within
    half the acceleration limit first, 0.23 deg on."""
    blend = blend_out(0.5, math.radians(9.0), 0.2, LIMITS)
    t = np.linspace(blend.t, blend.end, 4001)
    a = np.degrees([blend.at(x)[0] for x in t])
    assert a.max() == pytest.approx(9.0 + math.degrees(0.5 * 0.2 * 1.5 * 0.2 / 5.0), abs=1e-6)
    assert blend.brake_s == pytest.approx(1.5 * 0.2 / 5.0)


@pytest.mark.parametrize(("angle", "rate"), [(0.1, 0.4), (-0.05, 0.3), (0.0, -0.7), (0.1, 0.0)])
def test_the_blends_polynomials_are_its_curve(angle, rate):
    """What the twin drives (the blend's polynomial pieces) is what hub_driver drives (its
    curve), phase by phase."""
    blend = blend_out(0.2, angle, rate, LIMITS)
    for t0, coef, duration in blend.pieces():
        for tau in np.linspace(0.0, duration, 33):
            assert np.polyval(coef[::-1], tau) == pytest.approx(blend.at(t0 + tau)[0],
                                                                abs=1e-12)


def test_a_setpoint_that_would_carry_or_brake_past_the_bound_is_refused():
    """A correction ramping out at 0.3 rad/s is refused while still inside the bound, where
    its carry (3 periods) and a fall back's brake (13.5 mrad) would take it past: 9.1 deg."""
    state, c, r, t = StreamState(), 0.0, 0.0, 0.1
    for _ in range(1000):
        r = min(0.3, r + 8.0 * RULES.period_s)  # within the jump rule's acceleration
        c += r * RULES.period_s
        state, why = take(state, setpoint(t, c, r), t)
        if why is not None:
            break
        t += RULES.period_s
    assert why == "correction_bound"
    stop = 0.3 * hold_s(RULES) + brake_distance(0.3, LIMITS)
    assert RULES.max_correction_rad - stop - 0.3 * RULES.period_s <= c
    assert c <= RULES.max_correction_rad - stop + 0.3 * RULES.period_s
    # the fall back from the last one taken stays inside
    for k in range(1, RULES.missed_cycles + 2):
        state, _, fell = correction_at(RULES, state, t + k * RULES.period_s)
    assert fell is not None and state.blend is not None
    assert state.blend.peak <= RULES.max_correction_rad


def test_a_held_up_hub_holds_the_correction_after_the_carry():
    state, why = take(StreamState(), setpoint(0.100, 1e-5, 0.01), 0.100)
    assert why is None
    end = 0.100 + hold_s(RULES)
    assert carried(RULES, state, end)[0] == pytest.approx(1e-5 + 0.01 * hold_s(RULES))
    assert carried(RULES, state, end + 0.5) == (pytest.approx(1e-5 + 0.01 * hold_s(RULES)),
                                                 0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(drive=st.floats(-9.5, 9.5), turn=st.integers(0, 400),
       lag=st.floats(0.0, 0.0019),
       events=st.dictionaries(st.integers(0, 400), st.one_of(
           st.sampled_from(["garbage", "none"]), st.integers(2, 40)), max_size=12))
def test_whatever_streams_the_driven_correction_stays_bounded_and_continuous(drive, turn, lag,
                                                                              events):
    """A controller's stream that drives its correction out at ``drive`` rad/s^2 (within the
    acceleration limit and the jump rule) and back after ``turn`` periods, each setpoint
    ``lag`` late, with garbage in place of some setpoints, some missing, and some of the
    hub's cycles held up (``n`` periods): the correction driven never passes its bound, and
    between cycles on time never moves by more than the limits allow (the hub's goal cannot
    jump); nor does its blend out."""
    state = StreamState()
    last = 0.0
    t = 0.0
    for k in range(400):
        event = events.get(k)
        t += (event if isinstance(event, int) else 1) * RULES.period_s
        at = t - lag
        curve = MOVE.at(at)
        c, r, _ = carried(RULES, state, at)
        accel = drive if k < turn else -drive
        sp = StreamedSetpoint(at, curve[0] + c, curve[1] + r + accel * RULES.period_s,
                              curve[2] + accel)
        if event == "garbage":
            sp = StreamedSetpoint(at, curve[0] + 0.5, curve[1] + 3.0, 0.0)
        if event != "none":
            state, _ = accept(RULES, state, sp, MOVE.at(sp.move_time), t)
        state, driven, _ = correction_at(RULES, state, t)
        assert abs(driven[0]) <= RULES.max_correction_rad + 1e-12
        if event is None:
            step = abs(driven[0] - last)
            assert step <= JUMP_TOLERANCE_RAD + LIMITS.max_velocity * RULES.period_s * 2 + 1e-9
        last = driven[0]
    if state.blend is not None:
        assert state.blend.peak <= RULES.max_correction_rad + 1e-12
