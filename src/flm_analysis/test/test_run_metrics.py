"""Comparing runs sample by sample (flm_analysis.run_metrics), from samples with known timing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flm_analysis.run_metrics import curve_differences
from flm_common.bag.moves import build_run
from flm_common.trajectory import Move345

PERIOD = 0.004  # hub_driver's control period [s]
MOVE = Move345(0.0, math.radians(45.0), 1.0)


def a_run(origin_s: float, late_s: np.ndarray, seed: int = 0):
    """A move whose setpoints were due every PERIOD from ``origin_s`` after the rising edge
    (t = 0) and went out ``late_s`` after that (a host's wake-up jitter); the hub read at each
    cycle's due time, as the servo sampled it."""
    n = round(MOVE.duration / PERIOD) + 1
    due = origin_s + PERIOD * np.arange(n)
    hub = np.array([MOVE.at(min(t - origin_s, MOVE.duration))[0] for t in due])
    ns = 1_000_000_000
    edges = [(0, True), (round(MOVE.duration * ns), False)]
    t = np.arange(-0.3, 2.0, 1e-3)
    y = 1e-3 * np.sin(2 * math.pi * 3 * np.clip(t, 0, None))
    lasers = {laser: ((t * ns).astype(np.int64), 0.1 + y + np.random.default_rng(seed)
                      .normal(0, 1e-6, len(t))) for laser in ("tip", "mid")}
    return build_run("run", "synthetic", edges, lasers,
                     (np.rint(due * ns).astype(np.int64), hub),
                     (np.rint((due + late_s) * ns).astype(np.int64), hub))


@pytest.mark.parametrize("seed", range(5))
def test_the_hubs_are_compared_on_their_own_schedules_despite_late_setpoints(seed):
    rng = np.random.default_rng(seed)
    n = round(MOVE.duration / PERIOD) + 1
    # most setpoints out within 0.3 ms of their due time, one in four 0.5-3 ms late: the median
    # of their differences is off the period, and a schedule from it drifts by milliseconds
    late = np.where(rng.random(n) < 0.75, rng.uniform(0.05e-3, 0.3e-3, n),
                    rng.uniform(0.5e-3, 3e-3, n))
    base = a_run(0.0, np.zeros(n))
    other = a_run(2.6e-3, late, seed)  # another clock: its schedule 2.6 ms after its edge
    diff = curve_differences(base, other)
    # the same hub motion at up to 84 deg/s: 0.1 ms of misalignment would be 0.008 deg (the
    # least late setpoints are 0.05 ms late: the origin is found within about that)
    assert diff["hub_p99_diff_deg"] < 0.01
    assert diff["hub_max_diff_deg"] < 0.015


@pytest.mark.fault_drill
def test_a_stale_edge_from_before_the_recording_is_ignored():
    """a transient-local trigger hands a new subscriber edges from before
    the recording; the run aligns on its own move, not on a stale edge 30 s earlier."""
    ns = 1_000_000_000
    t = np.arange(-0.3, 2.0, 1e-3)
    lasers = {laser: ((t * ns).astype(np.int64), 0.1 + 0.0 * t) for laser in ("tip", "mid")}
    edges = [(-30 * ns, True), (-29 * ns, False), (0, True), (ns, False)]
    run = build_run("run", "synthetic", edges, lasers, None, None)
    assert run.move_s == pytest.approx(1.0)
    assert run.t["tip"][0] == pytest.approx(-0.3)


def test_the_next_moves_setpoints_in_the_bag_are_not_this_moves():
    """Repeats: a trial's bag may hold the start of the move back (its margin after); the
    trigger is compared with the trial's own last setpoint, not the next move's."""
    from flm_analysis.run_metrics import metrics

    run = a_run(0.0, np.zeros(round(MOVE.duration / PERIOD) + 1))
    ns = 1_000_000_000
    back = 2.0 + PERIOD * np.arange(100)  # the move back, 1 s after this one ended
    stamps = np.concatenate([np.rint(run.ref_t * ns), np.rint(back * ns)]).astype(np.int64)
    angles = np.concatenate([run.ref_angle, np.full(len(back), MOVE.target)])
    edges = [(0, True), (round(MOVE.duration * ns), False)]
    lasers = {laser: ((run.t[laser] * ns).astype(np.int64), 0.1 + run.deflection[laser])
              for laser in ("tip", "mid")}
    hub = (np.rint(run.hub_t * ns).astype(np.int64), run.hub_angle)
    again = build_run("run", "synthetic", edges, lasers, hub, (stamps, angles))
    assert len(again.ref_t) == len(run.ref_t)
    rise_ms, fall_ms = metrics(again).trigger_vs_setpoints_ms
    assert abs(rise_ms) < 1e-6 and abs(fall_ms) < 1e-6
