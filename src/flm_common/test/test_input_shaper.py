"""The input shapers of the hub's move: the impulses held against the textbook's residual
vibration of a damped mode (Singer & Seering 1990, Singhose et al. 1994: V(w, zeta) =
e^(-zeta w t_n) |sum_i A_i e^(zeta w t_i) e^(j w_d t_i)|), the shaped curve and its pieces, and
the validation both hub nodes share."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flm_common.input_shaper import (
    EI_VIBRATION,
    MAX_MODES,
    ShapedMove,
    ShaperSpec,
    move_pieces,
    pieces_of,
    shaped,
)
from flm_common.move_validation import (
    MoveLimits,
    MoveRejected,
    command_result,
    shaper_from_parameters,
    validate_move,
)
from flm_common.trajectory import Move345

LIMITS = MoveLimits(math.radians(-90), math.radians(90), 2.0, 10.0)
BASE = Move345(0.0, math.radians(45.0), 1.0)


def residual_vibration(impulses, hz: float, zeta: float) -> float:
    """The textbook's V: the residual amplitude of a mode of ``hz`` [Hz] and ``zeta`` after the
    impulses, relative to a single unit impulse's."""
    w = 2.0 * math.pi * hz
    wd = w * math.sqrt(1.0 - zeta**2)
    tn = impulses[-1][0]
    c = sum(a * math.exp(zeta * w * t) * math.cos(wd * t) for t, a in impulses)
    s = sum(a * math.exp(zeta * w * t) * math.sin(wd * t) for t, a in impulses)
    return math.exp(-zeta * w * tn) * math.hypot(c, s)


@pytest.mark.parametrize("zeta", [0.0, 0.001, 0.05, 0.2])
@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
def test_impulses_sum_to_one_and_cancel_the_mode_as_designed(kind, zeta):
    spec = ShaperSpec(kind, 2.15, zeta)
    impulses = spec.impulses()
    assert sum(a for _, a in impulses) == pytest.approx(1.0, abs=1e-12)
    assert all(a > 0 for _, a in impulses) and impulses[0][0] == 0.0
    half = 0.5 / (2.15 * math.sqrt(1.0 - zeta**2))
    assert spec.delay == pytest.approx(half if kind == "zv" else 2.0 * half)
    v = residual_vibration(impulses, 2.15, zeta)
    if kind == "ei":
        if zeta == 0.0:
            assert v == pytest.approx(EI_VIBRATION, abs=1e-12)  # what EI tolerates there
    else:
        assert v < 1e-12


@settings(max_examples=200, deadline=None, derandomize=True)
@given(kind=st.sampled_from(["zv", "zvd", "ei"]),
       modes=st.lists(st.tuples(st.floats(0.5, 200.0), st.floats(0.0, 0.1)), min_size=1,
                      max_size=3))
def test_a_convolved_shaper_cancels_every_one_of_its_modes(kind, modes):
    """The convolution of one-mode shapers: unit sum, positive impulses, the delays added, and
    the textbook's V at each mode at most what that mode's own one-mode shaper leaves (the V of
    a convolution is the product of its factors' V, each <= 1): 0 for ZV and ZVD, EI's
    tolerance for EI."""
    (hz, zeta), *more = modes
    spec = ShaperSpec(kind, hz, zeta, tuple(more))
    impulses = spec.impulses()
    assert sum(a for _, a in impulses) == pytest.approx(1.0, abs=1e-12)
    assert all(a > 0 for _, a in impulses) and impulses[0][0] == 0.0
    assert all(t2 > t1 for (t1, _), (t2, _) in itertools.pairwise(impulses))
    assert spec.delay == pytest.approx(sum(ShaperSpec(kind, h, z).delay for h, z in modes))
    for h, z in modes:
        own = residual_vibration(ShaperSpec(kind, h, z).impulses(), h, z)
        assert residual_vibration(impulses, h, z) <= own + 1e-9, (h, z)
        assert own < (1e-9 if kind != "ei" else 0.1)


def test_a_convolved_shaper_merges_the_impulses_its_modes_share():
    """A mode given twice: ZV convolved with itself has its two middle impulses at the same
    time, merged into one: ZVD's times and (undamped) amplitudes."""
    twice = ShaperSpec("zv", 10.0, 0.0, ((10.0, 0.0),))
    assert [t for t, _ in twice.impulses()] == pytest.approx(
        [t for t, _ in ShaperSpec("zvd", 10.0).impulses()])
    assert [a for _, a in twice.impulses()] == pytest.approx([0.25, 0.5, 0.25])
    with pytest.raises(ValueError, match="at most"):
        ShaperSpec("zv", 10.0, 0.0, ((11.0, 0.0),) * MAX_MODES)
    with pytest.raises(ValueError, match="> 0 Hz"):
        ShaperSpec("zv", 10.0, 0.0, ((-1.0, 0.0),))


def test_zvd_is_flat_in_frequency_and_ei_flatter_still():
    """ZVD's residual has zero slope at the design frequency; 10 % off it, ZVD and EI leave
    far less than ZV (the robustness they are chosen for)."""
    hz = 2.15
    off = {k: residual_vibration(ShaperSpec(k, hz).impulses(), 1.1 * hz, 0.0)
           for k in ("zv", "zvd", "ei")}
    assert off["zv"] > 0.15 and off["zvd"] < 0.03 and off["ei"] < off["zvd"]
    slope = (residual_vibration(ShaperSpec("zvd", hz).impulses(), hz * 1.001, 0.0)
             - residual_vibration(ShaperSpec("zvd", hz).impulses(), hz * 0.999, 0.0)) / 0.002
    assert abs(slope) < 1e-4


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
def test_the_shaped_curve_its_samples_and_its_pieces_agree(kind):
    move = ShapedMove(BASE, ShaperSpec(kind, 2.15, 0.001))
    t = np.linspace(-0.1, move.duration + 0.2, 777)
    angle, rate, accel = move.sample(t)
    for ti, a, r, c in zip(t[::37], angle[::37], rate[::37], accel[::37], strict=True):
        assert move.at(float(ti)) == pytest.approx((a, r, c), abs=1e-12)
    # the polynomial pieces (what the twin integrates) reproduce the curve
    pieces = pieces_of(move)
    starts = np.array([p[0] for p in pieces])
    for ti, a in zip(t, angle, strict=True):
        k = max(0, int(np.searchsorted(starts, ti, side="right")) - 1)
        tau = max(0.0, ti - starts[k])
        assert np.polyval(pieces[k][1][::-1], tau) == pytest.approx(a, abs=1e-12)
    assert move.at(move.duration) == pytest.approx((BASE.target, 0.0, 0.0), abs=1e-12)
    assert move.duration == pytest.approx(BASE.duration + move.shaper.delay)
    # a sum of delayed copies with positive weights summing to one: never steeper
    assert move.peak_rate <= BASE.peak_rate + 1e-12
    assert move.peak_accel <= BASE.peak_accel + 1e-9


def test_the_plain_move_as_pieces():
    (t0, c0), (t1, c1) = move_pieces(BASE)
    assert (t0, t1) == (0.0, 1.0) and c1[0] == BASE.target
    assert np.polyval(c0[::-1], 0.5) == pytest.approx(BASE.at(0.5)[0])
    assert shaped(BASE, None) is BASE and shaped(BASE, ShaperSpec("none", 0.0)) is BASE


@pytest.mark.parametrize("kind, hz, zeta, message", [
    ("zvx", 2.0, 0.0, "move.shaper must be one of"),
    ("zv", -1.0, 0.0, "frequency must be > 0"),
    ("zv", math.nan, 0.0, "frequency must be > 0"),
    ("zvd", 2.0, 1.0, "damping ratio must be in"),
])
def test_bad_shapers(kind, hz, zeta, message):
    with pytest.raises(ValueError, match=message):
        ShaperSpec(kind, hz, zeta)


def test_a_node_without_a_model_needs_the_frequency_given():
    assert shaper_from_parameters("none", 0.0, 0.0, lambda: None) is None
    with pytest.raises(MoveRejected, match=r"needs move\.shaper_hz here"):
        shaper_from_parameters("zvd", 0.0, 0.0, lambda: None)
    assert shaper_from_parameters("zvd", 0.0, 0.5, lambda: [(2.0, 0.01)]) == \
        ShaperSpec("zvd", 2.0, 0.01)  # the model's mode, damping and all
    assert shaper_from_parameters("zv", 0.0, 0.0, lambda: [(12.6, 0.001), (6.2, 0.02)]) == \
        ShaperSpec("zv", 12.6, 0.001, ((6.2, 0.02),))  # the model's modes, all of them
    assert shaper_from_parameters("zv", 3.0, 0.02, lambda: None) == ShaperSpec("zv", 3.0, 0.02)
    with pytest.raises(MoveRejected, match="rejected: the shaper's frequency"):
        shaper_from_parameters("zv", -3.0, 0.0, lambda: None)


def test_further_modes_come_with_their_damping_or_none():
    """move.shaper_more_hz / move.shaper_more_zeta: convolved with the first mode's shaper;
    the ratios one per mode, or none (0 each); a mismatch is refused, naming both."""
    assert shaper_from_parameters("zvd", 3.0, 0.01, lambda: None, [7.0, 11.0]) == \
        ShaperSpec("zvd", 3.0, 0.01, ((7.0, 0.0), (11.0, 0.0)))
    assert shaper_from_parameters("zvd", 3.0, 0.01, lambda: None, [7.0], [0.02]) == \
        ShaperSpec("zvd", 3.0, 0.01, ((7.0, 0.02),))
    with pytest.raises(MoveRejected, match=r"move\.shaper_more_zeta has 2 damping ratios for 1"):
        shaper_from_parameters("zv", 3.0, 0.0, lambda: None, [7.0], [0.0, 0.1])
    with pytest.raises(MoveRejected, match="frequency must be > 0"):
        shaper_from_parameters("zv", 3.0, 0.0, lambda: None, [0.0])


def test_the_answer_gives_the_whole_duration_and_what_the_shaper_added():
    spec = ShaperSpec("zvd", 2.0, 0.0)
    ok, text = command_result(lambda: validate_move(0.0, math.radians(45), 1.0, LIMITS, False,
                                                    spec))
    assert ok and text == ("accepted: 0.000 -> 45.000 deg in 1.5 s (the 1 s 3-4-5 move with the "
                           "zvd shaper at 2 Hz, zeta 0: +0.5 s)")


def test_the_limits_hold_on_the_shaped_curve():
    """A move whose plain curve breaks the acceleration limit may pass once shaped (its peak is
    lower), and one whose shaped curve breaks it is refused with the shaped figure."""
    limits = MoveLimits(math.radians(-90), math.radians(90), 2.0, 4.0)
    with pytest.raises(MoveRejected, match=r"peak acceleration 5\.7735"):
        validate_move(0.0, math.radians(45), 1.0, limits, False)
    shaped_ok = validate_move(0.0, math.radians(45), 1.0, limits, False,
                              ShaperSpec("zvd", 1.0, 0.0))
    assert isinstance(shaped_ok, ShapedMove) and shaped_ok.peak_accel <= 4.0
    with pytest.raises(MoveRejected, match=r"the zv-shaped move's peak rate 2\.401 rad/s"):
        validate_move(0.0, math.radians(45), 0.6, limits, False, ShaperSpec("zv", 8.0, 0.0))
    fast = MoveLimits(math.radians(-90), math.radians(90), 10.0, 4.0)
    with pytest.raises(MoveRejected, match="the zv-shaped move's peak acceleration"):
        validate_move(0.0, math.radians(45), 0.6, fast, False, ShaperSpec("zv", 8.0, 0.0))



def test_a_move_from_an_integer_angle_samples_as_floats():
    """Move345(0, ...) is what a script writes: the shaped curve's arrays are float anyway."""
    move = ShapedMove(Move345(0, 1, 1), ShaperSpec("zv", 2.0))
    angle, rate, _ = move.sample([0.0, 0.6, 2.0])
    assert angle.dtype == float and angle.tolist() == pytest.approx(
        [move.at(0.0)[0], move.at(0.6)[0], 1.0])
    assert rate[-1] == 0.0
