import math

import numpy as np
import pytest

from flm_common.trajectory import PEAK_ACCEL_FACTOR, PEAK_RATE_FACTOR, Move345

MOVES = [(0.0, math.pi / 4, 1.0), (0.3, -0.5, 2.5), (-1.0, 2.0, 0.2)]


@pytest.mark.parametrize(("start", "delta", "duration"), MOVES)
def test_boundary_conditions_of_eq_4(start, delta, duration):
    move = Move345(start, delta, duration)
    pos, rate, acc = move.sample([0.0, duration])
    assert pos == pytest.approx([start, start + delta], abs=1e-15)
    assert rate == pytest.approx([0.0, 0.0], abs=1e-15)
    assert acc == pytest.approx([0.0, 0.0], abs=1e-15)


@pytest.mark.parametrize(("start", "delta", "duration"), MOVES)
def test_holds_before_and_after_the_move(start, delta, duration):
    move = Move345(start, delta, duration)
    pos, rate, acc = move.sample([-1.0, duration + 1.0])
    assert pos.tolist() == [start, start + delta]
    assert rate.tolist() == [0.0, 0.0]
    assert acc.tolist() == [0.0, 0.0]


@pytest.mark.parametrize(("start", "delta", "duration"), MOVES)
def test_symmetric_about_the_midpoint(start, delta, duration):
    move = Move345(start, delta, duration)
    t = np.linspace(0.0, duration, 101)
    pos, rate, acc = move.sample(t)
    back_pos, back_rate, back_acc = move.sample(duration - t)
    np.testing.assert_allclose(pos - start, delta - (back_pos - start), atol=1e-12)
    np.testing.assert_allclose(rate, back_rate, atol=1e-12)
    np.testing.assert_allclose(acc, -back_acc, atol=1e-9)


@pytest.mark.parametrize(("start", "delta", "duration"), MOVES)
def test_peaks_match_closed_form(start, delta, duration):
    move = Move345(start, delta, duration)
    t = np.linspace(0.0, duration, 200001)
    _, rate, acc = move.sample(t)
    assert np.abs(rate).max() == pytest.approx(move.peak_rate, rel=1e-9)
    assert np.abs(acc).max() == pytest.approx(move.peak_accel, rel=1e-8)
    assert move.peak_rate == pytest.approx(PEAK_RATE_FACTOR * abs(delta) / duration)
    assert move.peak_accel == pytest.approx(5.7735 * abs(delta) / duration**2, rel=1e-4)
    assert pytest.approx(5.7735, rel=1e-5) == PEAK_ACCEL_FACTOR


@pytest.mark.parametrize(("start", "delta", "duration"), MOVES)
def test_rate_and_acceleration_are_derivatives(start, delta, duration):
    move = Move345(start, delta, duration)
    t = np.linspace(0.0, duration, 4001)
    pos, rate, acc = move.sample(t)
    np.testing.assert_allclose(np.gradient(pos, t), rate, atol=2e-5 * move.peak_rate + 1e-12)
    np.testing.assert_allclose(np.gradient(rate, t), acc, atol=2e-3 * move.peak_accel)


def test_scalar_form_matches_the_vector_form():
    move = Move345(0.1, math.pi / 4, 1.0)
    for t in (-0.5, 0.0, 0.1234, 0.5, 0.87, 1.0, 3.0):
        vec = [float(v) for v in move.sample(t)]
        assert move.at(t) == pytest.approx(vec, abs=1e-14)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf])
def test_bad_duration_is_refused(duration):
    with pytest.raises(ValueError, match="duration"):
        Move345(0.0, 1.0, duration)
