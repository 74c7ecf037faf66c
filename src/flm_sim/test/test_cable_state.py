"""The cable state (flm_sim.physics.cable_state) against what the twin's chain does: the first
frequency the suite reports against the spectrum of the twin's own residual after the move, on
a grid of presets, pairs, payloads and pretensions; the state's claims against the chain's
cable tensions; and the frequencies against an Euler-Bernoulli beam model written apart from
flm (beam_fe), the outside reference."""

import math

import beam_fe  # the outside reference: a beam FE model written apart from flm
import numpy as np
import pytest
from design_grid import GRID, grid_config, grid_id

from flm_common.trajectory import Move345
from flm_sim.physics.cable_state import DEFAULT_MOVE, cable_state, variant_for
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import preset
from flm_sim.physics.modes import first_mode, natural_modes

#: how long the residual is taken after the move: at least this [s], and this many periods
RESIDUAL_S = 4.0
RESIDUAL_PERIODS = 25


def _spectral_peak(t, y, near_hz, band=0.15):
    """The frequency of the largest peak of |FFT| (Hann window, zero-padded 64x, parabolic
    interpolation) within ``band`` of ``near_hz``; None if the largest value sits on the band's
    edge (a skirt, not a peak)."""
    y = y - y.mean()
    dt = float(np.median(np.diff(t)))
    n = 1 << math.ceil(math.log2(len(y) * 64))
    spectrum = np.abs(np.fft.rfft(y * np.hanning(len(y)), n))
    freqs = np.fft.rfftfreq(n, dt)
    inside = np.flatnonzero(np.abs(freqs / near_hz - 1.0) <= band)
    i = inside[int(np.argmax(spectrum[inside]))]
    if i in (inside[0], inside[-1]):
        return None, 0.0
    a, b, c = np.log(spectrum[i - 1:i + 2])
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return float(freqs[i] + shift * (freqs[1] - freqs[0])), float(spectrum[i])


@pytest.fixture(scope="module")
def residuals():
    """Each grid case's twin run: the default move and RESIDUAL_S (or RESIDUAL_PERIODS of the
    first mode) after it."""
    out = {}
    for case in GRID:
        config = grid_config(*case)
        periods = RESIDUAL_PERIODS / natural_modes(config, count=1).frequencies_hz[0]
        res = ChainModel(config).simulate(
            DEFAULT_MOVE, DEFAULT_MOVE.duration + max(RESIDUAL_S, periods), output_rate=1000.0)
        after = res.t > DEFAULT_MOVE.duration
        out[case] = (res.t[after], res.sensor_deflection[after])
    return out


@pytest.mark.parametrize("case", GRID, ids=grid_id)
def test_the_reported_first_frequency_is_the_twins_own_ringing_within_half_a_percent(
        case, residuals):
    """What flm modes, shape and the twin report by default (no variant named) against the
    spectrum of the tip's and the mid-link's deflection after the move. With the variant the
    suite used to default to ("taut"), the unpretensioned pairs were 10-40 % off."""
    config = grid_config(*case)
    state = cable_state(config)
    assert state.linear, state.describe()
    reported = natural_modes(config, count=1).frequencies_hz[0]
    assert first_mode(config)[0] == pytest.approx(reported, rel=1e-12)
    t, deflection = residuals[case]
    # the first mode shows where it is largest relative to the others: the larger peak of the
    # two lasers near it
    peaks = [_spectral_peak(t, deflection[:, k], reported) for k in (0, 1)]
    measured = max(peaks, key=lambda p: p[1])[0]
    assert measured is not None, "no peak near the reported frequency"
    assert measured == pytest.approx(reported, rel=5e-3), state.describe()


@pytest.mark.parametrize("name", ["nominal", "paper"])
@pytest.mark.parametrize("pairs", [1, 2])
@pytest.mark.parametrize("t0", [0.1, 0.3, 1.0, 2.0, 5.0, 20.0])
def test_the_state_says_what_the_chains_cable_tensions_do(name, pairs, t0):
    """taut: no cable's tension reaches 0 in the move or after it, and the swing reported is
    the chain's within 2 % (the linear model's, well below T0; the chain's own, nearer);
    slack_in_move: a cable slackens in the move, none after;
    partly_slack: a cable slackens after the move too."""
    config = preset(name, {"cables.pairs": pairs, "cables.pretension": t0})
    state = cable_state(config)
    res = ChainModel(config).simulate(DEFAULT_MOVE, DEFAULT_MOVE.duration + 1.0,
                                      output_rate=2000.0)
    during = res.t <= DEFAULT_MOVE.duration
    low_move = res.tensions[during].min()
    low_after = res.tensions[~during].min()
    slack = 0.01 * t0
    if state.state == "taut":
        assert low_move > slack and low_after > slack
        assert state.swing_move_n == pytest.approx(t0 - low_move, rel=0.02)
    elif state.state == "slack_in_move":
        assert low_move <= slack < low_after
    else:
        assert state.state == "partly_slack"
        assert low_after <= slack
        assert not state.linear and "no linear model is exact" in state.describe()


def test_a_partly_slack_pair_rings_between_the_two_variants():
    """0.02 N on the nominal link: the residual's frequency is neither variant's, between them;
    the state says so and names a pretension that keeps the cables taut, which does."""
    config = preset("nominal", {"cables.pairs": 1, "cables.pretension": 0.02})
    state = cable_state(config)
    assert state.state == "partly_slack"
    taut = natural_modes(config, "taut", 1).frequencies_hz[0]
    one = natural_modes(config, "one_cable", 1).frequencies_hz[0]
    res = ChainModel(config).simulate(DEFAULT_MOVE, 4.0, output_rate=1000.0)
    after = res.t > DEFAULT_MOVE.duration
    f, _ = _spectral_peak(res.t[after], res.sensor_deflection[after, 1], 0.5 * (taut + one),
                          band=0.2)
    assert one * 1.01 < f < taut * 0.99
    enough = state.linear_swing_n * 1.05
    assert cable_state(config.with_overrides({"cables.pretension": enough})).state == "taut"


def test_the_state_follows_the_move_it_is_decided_for():
    """A smaller move swings the tensions proportionally less: 1 N that slackens in the 45 deg
    move holds through a 10 deg one."""
    config = preset("nominal", {"cables.pairs": 1, "cables.pretension": 1.0})
    assert cable_state(config).state == "slack_in_move"
    small = cable_state(config, Move345(0.0, math.radians(10.0), 1.0))
    assert small.state == "taut"
    assert small.linear_swing_n == pytest.approx(
        cable_state(config).linear_swing_n * 10 / 45, rel=1e-3)


def test_no_pretension_and_no_cables_need_no_model_run():
    assert cable_state(preset("nominal", {"cables.pairs": 0})).state == "no_cables"
    state = cable_state(preset("nominal", {"cables.pairs": 2, "cables.pretension": 0.0}))
    assert (state.state, state.variant) == ("one_cable", "one_cable")
    assert variant_for(preset("paper", {"cables.pairs": 1})) == "taut"


@pytest.mark.parametrize(("pairs", "t0", "payload"),
                         [(0, 0.0, 0.18), (1, 0.0, 0.18), (2, 0.0, 0.18), (1, 0.0, 0.06),
                          (1, 5.0, 0.18), (2, 20.0, 0.06)])
def test_the_state_frequencies_are_an_independent_beams(pairs, t0, payload):
    """The chain at N = 80 in its state's variant against the Euler-Bernoulli beam of beam_fe
    (one cable of each pair without pretension, both with it), first two modes within 0.5 %."""
    config = preset("nominal", {"cables.pairs": pairs, "cables.pretension": t0,
                                "payload.mass": payload, "link.segments": 80})
    link, cables = config.link, config.cables
    beam = beam_fe.natural_frequencies(
        length=link.length, ei=link.flexural_rigidity,
        mass_per_length=link.density * link.area, tip_mass=config.payload.tip_mass,
        attach_x=cables.attach_x[:pairs], anchor=cables.anchor_offset,
        cable_ea=cables.youngs_modulus * cables.area, pretension=t0, count=2)
    chain = natural_modes(config, count=2).frequencies_hz
    assert chain == pytest.approx(beam, rel=5e-3)
