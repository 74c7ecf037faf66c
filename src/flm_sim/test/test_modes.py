import numpy as np
import pytest

from flm_sim.physics.modes import clamped_pinned_peak, convergence, natural_modes
from flm_sim.physics.references import EULER_BERNOULLI_HZ


@pytest.mark.parametrize(("pairs", "key"), [(0, "no_cables"), (1, "one_pair_taut")])
def test_converges_to_euler_bernoulli_within_0p1_percent_at_n40(nominal, pairs, key):
    f = natural_modes(nominal.with_overrides({"cables.pairs": pairs, "link.segments": 40}),
                      "taut")
    assert f.frequencies_hz[0] == pytest.approx(EULER_BERNOULLI_HZ[key], rel=1e-3)


@pytest.mark.parametrize("pairs", [0, 1, 2])
def test_error_falls_as_one_over_n_squared(nominal, pairs):
    cfg = nominal.with_overrides({"cables.pairs": pairs})
    rows = convergence(cfg, segments=(10, 20, 40, 80, 160), count=1)
    f = np.array([r["frequencies_hz"][0] for r in rows])
    # Richardson: with error ~ C / N^2 the limit is f(2N) + (f(2N) - f(N)) / 3
    limit = f[-1] + (f[-1] - f[-2]) / 3.0
    err = np.abs(f[:-1] - limit)
    ratios = err[:-1] / err[1:]
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios
    assert np.all(f[:-1] < limit)  # from below, as with the paper's hub spring 2EI/L


@pytest.mark.parametrize(
    ("pairs", "variant", "n10", "n40"),
    [(2, "taut", 31.47, 31.51), (1, "one_cable", 18.45, 18.55), (2, "one_cable", 22.65, 22.685)],
)
def test_matches_the_independent_chain_reference(nominal, pairs, variant, n10, n40):
    for n, expected, rel in ((10, n10, 3e-3), (40, n40, 5e-4)):
        cfg = nominal.with_overrides({"cables.pairs": pairs, "link.segments": n})
        assert natural_modes(cfg, variant).frequencies_hz[0] == pytest.approx(expected, rel=rel)


def test_cables_stiffen_the_link_in_order(nominal):
    f = [natural_modes(nominal.with_overrides({"cables.pairs": p})).frequencies_hz[0]
         for p in (0, 1, 2)]
    assert f[0] < f[1] < f[2]


def test_clamped_pinned_first_mode_peaks_at_0p581():
    assert clamped_pinned_peak() == pytest.approx(0.5809, abs=1e-4)  # (the docstring said 0.5785)


def test_mode_shapes_are_normalized_and_start_at_the_clamp(nominal):
    res = natural_modes(nominal.with_overrides({"cables.pairs": 0}))
    assert np.allclose(np.abs(res.shapes).max(axis=1), 1.0)
    assert np.all(res.shapes[:, 0] == 0.0)
    assert res.shapes[0, -1] == pytest.approx(1.0)  # cantilever mode 1 peaks at the tip


def test_pretension_softens_bending_and_is_refused_beyond_buckling(nominal):
    base = nominal.with_overrides({"cables.pairs": 0})
    f0 = natural_modes(base).frequencies_hz[0]
    # a pair pulling on the tip compresses the link; without lateral stiffness (Ec tiny)
    # this only softens it, and far enough it buckles
    soft = nominal.with_overrides({"cables.youngs_modulus": 1e3, "cables.pretension": 20.0})
    assert natural_modes(soft).frequencies_hz[0] < f0
    with pytest.raises(ValueError, match="unstable"):
        natural_modes(nominal.with_overrides({"cables.youngs_modulus": 1e3,
                                              "cables.pretension": 80.0}))


@pytest.mark.parametrize(("support", "segments", "tolerance"),
                         [("free", 20, 0.02), ("free", 40, 0.005), ("pinned", 20, 0.03),
                          ("pinned", 40, 0.007)])
def test_the_chains_mode_shapes_are_the_beams(support, segments, tolerance):
    """Fig. 5: the chain's first three mode shapes (no payload; tip free, or pinned as by
    infinitely stiff tip cables) against the analytic Euler-Bernoulli ones, closer as N grows."""
    from flm_sim.physics.config import preset
    from flm_sim.physics.modes import euler_bernoulli_shapes, natural_modes, pinned_tip_modes

    cfg = preset("nominal").with_overrides({"cables.pairs": 0, "payload.mass": 0.0,
                                            "link.segments": segments})
    chain = natural_modes(cfg, "taut", 3) if support == "free" else pinned_tip_modes(cfg, 3)
    beam = euler_bernoulli_shapes(support, chain.x / cfg.link.length, 3)
    assert np.abs(beam - chain.shapes).max() < tolerance


def test_the_hammer_tests_peaks_are_the_modes():
    """Fig. 11 on the twin: an impulse at the tip, the tip laser's spectrum; with the paper
    preset's taut cables (a linear link) its peaks are the chain's natural frequencies, each
    within a bin of the 8 s record."""
    from flm_sim.physics.config import preset
    from flm_sim.physics.hammer import hammer_test

    for pairs in (0, 1, 2):
        result = hammer_test(preset("paper").with_overrides({"cables.pairs": pairs}))
        bin_hz = result.frequency_hz[1]
        assert np.abs(result.peaks_hz(3) - result.modal_hz).max() <= bin_hz, pairs
