"""What the vibration_controller does with what it hears (flm_sim.control.runner), without
ROS: the DAQ's bursts, the hub's jittered stamps, the watchdogs. The setpoints are checked
against the LQG step fed the same samples directly (flm_sim.control.lqg_step)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flm_common.trajectory import Move345
from flm_sim.control.lqg_step import LqgStep
from flm_sim.control.runner import ControlRunner, RunnerSettings
from flm_sim.design.vibration_control import design_lqg
from flm_sim.physics.config import preset

MS = 1_000_000
T0 = 10**18  # the move's first setpoint [ns]
MOVE = Move345(0.0, math.radians(45.0), 1.0)
REST = 0.1


@pytest.fixture(scope="module")
def gains():
    return design_lqg(preset("nominal", {"cables.pairs": 0})).gains


@pytest.fixture(scope="module")
def two_laser_gains(gains):
    """Gains without the one-laser observers (a parameter file of before them)."""
    return dataclasses.replace(gains, m_without_tip=None, m_without_mid=None)


def started(gains, jitter_ns: int = 0) -> ControlRunner:
    runner = ControlRunner(gains, RunnerSettings(laser_lag_s=0.002))
    runner.jitter_ns = jitter_ns
    runner.refs_ms = 0
    for k in range(20):  # at rest before the move
        runner.on_laser(0, T0 - (20 - k) * MS, REST)
        runner.on_laser(1, T0 - (20 - k) * MS, REST)
    runner.on_moving(True, T0)
    runner.on_joint(T0, 0.0, 0.0)
    references(runner, 0)
    return runner


def references(runner: ControlRunner, upto_ms: int) -> None:
    """The hub's references up to ``upto_ms`` into the move, every 4 ms as its cycles send
    them, every other one ``runner.jitter_ns`` late."""
    while runner.refs_ms <= upto_ms:
        k = runner.refs_ms
        angle, rate, accel = MOVE.at(k * 1e-3)
        runner.on_reference(T0 + k * MS + (runner.jitter_ns if k % 8 else 0), angle, rate,
                            accel)
        runner.refs_ms += 4


def sample(runner: ControlRunner, k_ms: int, tip: float = REST, mid: float = REST) -> list:
    """The DAQ's sample taken k_ms into the move (stamped 2 ms earlier), both lasers."""
    references(runner, k_ms)
    return runner.on_laser(0, T0 + (k_ms - 2) * MS, tip) + \
        runner.on_laser(1, T0 + (k_ms - 2) * MS, mid)


def test_a_burst_of_samples_with_the_lasers_apart_steps_each_pair_on_the_grid(gains):
    runner = started(gains)
    out = []
    # the DAQ delivers 4 samples at once, all the tips first, then the mids
    references(runner, 4)
    stamps = [T0 + (k - 2) * MS for k in range(4)]  # stamp = DAQ instant - 2 ms lag
    for s in stamps:
        out += runner.on_laser(0, s, REST)
    assert out == []  # no pair is whole yet
    for s in stamps:
        out += runner.on_laser(1, s, REST)
    # the pairs at 0, 2 ms (the control period's grid), in order, at the DAQ's instants
    assert [round(o.move_time * 1e3) for o in out] == [0, 2]
    assert all(o.stamp_ns in stamps for o in out)


def test_the_setpoints_are_the_steps_of_the_lqg_fed_the_same_samples(gains):
    runner = started(gains)
    direct = LqgStep(gains)
    rng = np.random.default_rng(1)
    for k in range(0, 40, 2):
        tip, mid = REST + 1e-4 * rng.normal(), REST + 1e-4 * rng.normal()
        (out,) = sample(runner, k, tip, mid)
        t = k * 1e-3
        angle, rate, accel = MOVE.at(t)
        nominal = runner._ref
        # the runner's nominal: the newest reference extrapolated (its quadratic part), its
        # jerk the references' difference; the step fed those and the same lasers
        dt = (T0 + k * MS - nominal[0]) * 1e-9
        expect = direct.step(tip - REST, mid - REST,
                             -(nominal[1] + nominal[2] * dt + 0.5 * nominal[3] * dt * dt),
                             nominal[3], runner._jerk)
        assert out.move_time == pytest.approx(t)
        assert out.accel - expect.accel == pytest.approx(nominal[3], abs=1e-9)
        del angle, rate, accel


@pytest.mark.parametrize("jitter_ns", [900_000, 2_600_000, 3_900_000])
def test_jittered_reference_stamps_do_not_move_the_setpoints(gains, jitter_ns):
    """The hub sends every other cycle late, by up to almost a whole period: its curve's
    samples are put back on their slots, so the setpoints do not follow the jitter (the
    move's rate x 0.9 ms: 1.3 mrad; a cycle 2.6 ms late, rounded by its stamp to the next
    slot, put the curve 5.5 mrad off on the emulated rig, and the hub refused the setpoints
    as jumps)."""
    calm, jittered = started(gains), started(gains, jitter_ns=jitter_ns)
    for k in range(0, 400, 2):
        (a,) = sample(calm, k)
        (b,) = sample(jittered, k)
        assert a.angle == pytest.approx(b.angle, abs=2e-5), k


def test_a_slot_the_hub_dropped_leaves_the_others_on_theirs(gains):
    """A cycle held up past its slot: the hub drops it and sends the next one 1.5 periods
    after the last (its stamp halfway between two slots). The reference after the gap is put
    on its own slot, by its values, and the setpoints stay the calm run's (a slot amiss puts
    the curve 5.5 mrad off; the difference left is the controller's own answer to the gap's
    extrapolated curve)."""
    calm, dropped = started(gains), started(gains)
    for runner, skip in ((calm, None), (dropped, 200)):
        runner.outs = []
        for k in range(0, 400, 2):
            references_but(runner, k, skip)
            if runner.refs_ms - 4 == 204 and skip is not None:
                assert runner._ref[0] == T0 + 204 * MS  # its slot, not its stamp's
            runner.on_laser(0, T0 + (k - 2) * MS, REST)
            runner.outs += runner.on_laser(1, T0 + (k - 2) * MS, REST)
    for a, b in zip(calm.outs, dropped.outs, strict=True):
        assert a.angle == pytest.approx(b.angle, abs=2e-4), a.move_time


def references_but(runner: ControlRunner, upto_ms: int, skip_ms: int | None) -> None:
    """As :func:`references`, without the one at ``skip_ms``."""
    while runner.refs_ms <= upto_ms:
        k = runner.refs_ms
        if k != skip_ms:
            # the one after the dropped slot goes out 2 ms late
            late = 2 * MS if skip_ms is not None and k == skip_ms + 4 else 0
            runner.on_reference(T0 + k * MS + late, *MOVE.at(k * 1e-3))
        runner.refs_ms += 4


@pytest.mark.parametrize(("value", "why"), [(math.nan, "reads NaN"),
                                            (math.inf, "above its range"),
                                            (-math.inf, "below its range")])
def test_without_one_laser_observers_a_bad_laser_sample_stops_the_control_and_says_why(
        two_laser_gains, value, why):
    runner = started(two_laser_gains)
    sample(runner, 2)
    assert runner.on_laser(0, T0 + 2 * MS, value) == []
    assert runner.phase == "stopped" and why in runner.reason and "laser/tip" in runner.reason
    assert runner.on_laser(1, T0 + 2 * MS, REST) == []  # nothing more streams


def test_without_one_laser_observers_a_stalled_laser_stops_the_control(two_laser_gains):
    runner = started(two_laser_gains)
    for k in range(0, 90, 2):  # the mid laser goes silent after 10 ms
        runner.on_laser(0, T0 + k * MS, REST)
        if k <= 10:
            runner.on_laser(1, T0 + k * MS, REST)
    assert runner.phase == "stopped" and "laser/mid stalled" in runner.reason


def direct_twin(runner: ControlRunner, gains) -> LqgStep:
    """An LQG step in the runner's state now, to feed the same samples directly."""
    direct = LqgStep(gains)
    direct.x, direct.angle, direct.rate, direct.u = (runner.step.x.copy(), runner.step.angle,
                                                     runner.step.rate, runner.step.u)
    return direct


def expected(runner: ControlRunner, direct: LqgStep, k: int, tip: float, mid: float):
    nominal = runner._ref
    dt = (T0 + k * MS - nominal[0]) * 1e-9
    return direct.step(tip, mid, -(nominal[1] + nominal[2] * dt + 0.5 * nominal[3] * dt * dt),
                       nominal[3], runner._jerk, runner.settings.accel_limit)


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_a_bad_tip_sample_is_stepped_on_the_mid_laser_alone_until_the_tip_reads_again(
        gains, value):
    """With the one-laser observers (flm control design writes them): the tip reads NaN or
    out of range from 20 ms on; the control goes on, each step the LQG step fed no tip (its
    observer without it), and says so once; a good tip sample brings it back."""
    runner = started(gains)
    for k in range(0, 20, 2):
        sample(runner, k)
    direct = direct_twin(runner, gains)
    for k in range(20, 60, 2):
        (out,) = sample(runner, k, tip=value, mid=REST + 1e-4)
        want = expected(runner, direct, k, math.nan, 1e-4)
        assert out.accel - runner._ref[3] == pytest.approx(want.accel, abs=1e-12)
    assert runner.phase == "controlling" and list(runner.watchdog.lost) == ["laser/tip"]
    (event,) = runner.watchdog.events
    assert "laser/tip reads" in event and "controlling on laser/mid and the hub alone" in event
    runner.watchdog.events.clear()
    (out,) = sample(runner, 60)
    want = expected(runner, direct, 60, 0.0, 0.0)
    assert out.accel - runner._ref[3] == pytest.approx(want.accel, abs=1e-12)
    assert runner.watchdog.lost == {}
    assert runner.watchdog.events == ["laser/tip back at 0.058 s: controlling on both lasers "
                                      "again"]


def test_a_stalled_mid_laser_leaves_each_tip_sample_stepped_alone(gains):
    """The mid laser goes silent after 10 ms (unplugged: no samples, not NaN): after the
    stall time the tip's samples step by themselves, as the LQG step fed no mid; the
    samples of the stall time itself are lost (their pairs never whole), and the gap is
    propagated as any other."""
    runner = started(gains)
    outs = []
    for k in range(0, 140, 2):
        references(runner, k)
        outs += runner.on_laser(0, T0 + (k - 2) * MS, REST)
        if k <= 10:
            outs += runner.on_laser(1, T0 + (k - 2) * MS, REST)
    assert runner.phase == "controlling"
    assert "laser/mid stalled" in runner.watchdog.lost["laser/mid"]
    times = [round(o.move_time * 1e3) for o in outs]
    # the stall is seen once the tip's stamp is 50 ms past the mid's last (8 ms): from 62 ms
    # on, every tip sample of the control grid steps
    assert times[:6] == [0, 2, 4, 6, 8, 10] and 58 <= times[6] <= 62
    assert times[6:] == list(range(times[6], 140, 2))


def test_both_lasers_lost_stop_the_control(gains):
    runner = started(gains)
    sample(runner, 2)
    sample(runner, 4, tip=math.nan)
    assert runner.phase == "controlling"
    sample(runner, 6, tip=math.nan, mid=math.nan)
    assert runner.phase == "stopped" and runner.reason.startswith("both lasers lost")
    assert "laser/tip reads NaN" in runner.reason and "laser/mid reads NaN" in runner.reason
    assert sample(runner, 8) == []


def test_the_hub_falling_back_ends_the_control_until_the_next_move(gains):
    runner = started(gains)
    runner.on_hub_fallback("controller fallback at 0.1 s")
    assert runner.phase == "stopped" and "fell back" in runner.reason
    assert runner.on_laser(0, T0, REST) == [] and runner.on_laser(1, T0, REST) == []
    runner.on_moving(False, T0 + 1000 * MS)
    runner.on_moving(True, T0 + 5000 * MS)
    assert runner.phase == "waiting" and runner.moves == 2


@pytest.mark.parametrize("lost", [(), (40,), (40, 42), (100, 150, 152, 200)])
def test_after_lost_samples_the_setpoints_still_join_the_hubs_correction(gains, lost):
    """The DAQ's samples at ``lost`` ms never come (or came too late to step): the periods
    between ran on the correction the hub carried (flm_common.setpoint_stream), so the next
    setpoint joins it and the hub takes every one. The other side: the stream's own rules,
    as hub_driver and the twin apply them, with the emulated rig's 6 missed cycles."""
    from flm_common.move_validation import MoveLimits
    from flm_common.setpoint_stream import StreamedSetpoint, StreamRules, StreamState, accept

    rules = StreamRules(0.002, MoveLimits(-math.pi, math.pi, 2.0, 10.0), missed_cycles=6)
    runner = started(gains)
    state = StreamState()
    taken = 0
    for k in range(0, 300, 2):
        if k in lost:
            continue
        # the link ringing at 5 mm: the controller's correction moves
        ring = 5e-3 * math.sin(2 * math.pi * 3.3 * k * 1e-3)
        (out,) = sample(runner, k, REST + ring, REST + 0.4 * ring)
        sp = StreamedSetpoint(out.move_time, out.angle, out.rate, out.accel)
        state, why = accept(rules, state, sp, MOVE.at(out.move_time), out.move_time + 1e-3)
        assert why is None, (k, why)
        taken += 1
    assert taken == 150 - len(lost)
    assert abs(state.piece.rate) > 1e-3  # the correction moved: the test has something to join


@pytest.mark.parametrize(("late_ms", "stops"), [(20, False), (30, True)])
def test_samples_come_later_than_the_limit_stop_the_control(gains, late_ms, stops):
    """Each step's sample taken ``late_ms`` after its DAQ instant (a host whose load holds the
    controller's deliveries up): past max_age_s (25 ms) the control stops and says why, the
    hub falls back, rather than correcting the link from samples that stale."""
    runner = started(gains)
    for k in range(0, 20, 2):
        references(runner, k)
        stamp = T0 + (k - 2) * MS
        now = stamp + 2 * MS + late_ms * MS  # the sample's DAQ instant, then late_ms
        runner.on_laser(0, stamp, REST, now)
        runner.on_laser(1, stamp, REST, now)
    assert runner.stopped is stops
    if stops:
        assert runner.reason.startswith(f"its samples come {late_ms:.1f} ms late (limit 25 ms)")
        assert runner.steps == 0
    else:
        assert runner.steps == 10
