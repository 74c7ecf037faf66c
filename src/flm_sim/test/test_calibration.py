import numpy as np
import pytest

from flm_sim.design.calibration import (
    CalibrationError,
    Measurement,
    calibrate,
    stiffness_damping_beta,
)
from flm_sim.physics.config import load_presets, preset
from flm_sim.physics.modes import natural_modes


def frequencies(cfg):
    return [natural_modes(cfg.with_overrides({"cables.pairs": p}), "taut", 1).frequencies_hz[0]
            for p in (0, 1, 2)]


@pytest.mark.parametrize(("e", "ec", "t0"), [(150e9, 50e9, 5.0), (70e9, 20e9, 12.0)])
def test_recovers_known_parameters(nominal, e, ec, t0):
    truth = nominal.with_overrides({"link.youngs_modulus": e, "cables.youngs_modulus": ec,
                                    "cables.pretension": t0})
    data = [Measurement(p, f) for p, f in zip((0, 1, 2), frequencies(truth), strict=True)]
    result = calibrate(nominal, data)
    assert result.fitted["E"] == pytest.approx(e, rel=1e-5)
    assert result.fitted["Ec"] == pytest.approx(ec, rel=1e-4)
    assert result.fitted["T0"] == pytest.approx(t0, rel=1e-3)
    assert max(abs(r) for r in result.residuals_percent) < 1e-5


def test_recovers_e_alone_from_the_bare_link(nominal):
    truth = nominal.with_overrides({"link.youngs_modulus": 90e9, "cables.pairs": 0})
    f = natural_modes(truth, "taut", 1).frequencies_hz[0]
    result = calibrate(nominal, [Measurement(0, f)], unknowns=["E"])
    assert result.fitted["E"] == pytest.approx(90e9, rel=1e-6)


@pytest.mark.parametrize(
    ("data", "unknowns", "message"),
    [
        ([Measurement(0, 2.0)], ["E", "Ec"], "cannot determine 2 unknowns"),
        ([Measurement(0, 2.0), Measurement(0, 2.1)], ["E", "Ec"], "without cables"),
        ([], ["E"], "no measured frequencies"),
        ([Measurement(1, -3.0)], ["E"], "not a positive number"),
        ([Measurement(1, 20.0)], ["G"], "unknown parameter"),
    ],
)
def test_refuses_what_the_data_cannot_determine(nominal, data, unknowns, message):
    with pytest.raises(CalibrationError, match=message):
        calibrate(nominal, data, unknowns)


def test_refuses_a_parameter_the_data_are_blind_to(nominal):
    # one taut pair measured twice at 1 pair: E, Ec and T0 trade off against each other
    data = [Measurement(1, 20.0), Measurement(1, 20.0), Measurement(0, 2.15)]
    with pytest.raises(CalibrationError, match="do not determine"):
        calibrate(nominal, data)


def test_paper_preset_is_the_recorded_fit_reproduced():
    entry = load_presets()["paper"]
    record = entry["calibration"]
    data = [Measurement(m["pairs"], m["frequency_hz"], record["variant"])
            for m in record["measured"]]
    result = calibrate(preset(record["base_preset"]), data, record["unknowns"])
    for path, value in result.config_overrides.items():
        section, key = path.split(".")
        assert entry[section][key] == pytest.approx(value, rel=1e-6)
    paper = preset("paper")
    assert frequencies(paper) == pytest.approx([1.191, 6.244, 12.466], rel=1e-6)
    # the record names the N it was fitted at, and what the same values give converged: the
    # fit holds at N = 20 only (the one-pair frequency is 0.9 % higher converged)
    assert record["segments"] == paper.link.segments == 20
    converged = [natural_modes(paper.with_overrides(
        {"cables.pairs": m["pairs"], "link.segments": record["converged_segments"]}), "taut", 1)
        .frequencies_hz[0] for m in record["measured"]]
    # (N = 160, near buckling at rest: one BLAS thread against two moves the solve's last
    # digits by 2e-7 relative, what the record's six figures cannot tell)
    assert record["converged_hz"] == pytest.approx(converged, rel=1e-6)
    assert record["converged_hz"][1] == pytest.approx(6.301, abs=0.002)


def test_beta_gives_the_measured_damping_ratio(nominal):
    cfg = nominal.with_overrides({"cables.pairs": 0})
    beta = stiffness_damping_beta(cfg, 0.02)
    f = natural_modes(cfg, "taut", 1).frequencies_hz[0]
    # no cables: all stiffness is bending, so zeta = beta * omega / 2 exactly
    assert beta * 2 * 3.141592653589793 * f / 2.0 == pytest.approx(0.02, rel=1e-6)


def first_mode_damping_ratio(config):
    """phi^T C phi / (2 omega) of the first (mass-normalized) mode in the configuration's cable
    state (one cable of each pair without pretension): C from the joint dampers."""
    from flm_sim.physics.cable_state import variant_for
    from flm_sim.physics.chain import ChainModel
    from flm_sim.physics.linearization import generalized_eigh, linearize

    model = ChainModel(config)
    m, k = linearize(model, variant_for(config))
    w2, vecs = generalized_eigh(k, m)
    phi = vecs[:, 0]
    rel = np.diff(np.concatenate([[0.0], phi]))  # each joint's relative rotation
    return float(np.sum(model.cj * rel**2) / (2.0 * np.sqrt(w2[0])))


def test_the_paper_fit_says_it_is_exact_by_construction_and_near_buckling():
    """Three frequencies, three unknowns: no residual and no degree of freedom to test the
    model with; the link at rest under about 73 % of its buckling load; and the fit's residuals
    on the paper's hammer frequencies, which it was not fitted to."""
    from flm_sim.physics.references import PAPER_ANSYS_HZ, PAPER_HAMMER_HZ

    res = calibrate(preset("nominal"), [Measurement(p, f) for p, f in enumerate(PAPER_ANSYS_HZ)],
                    held_out=[Measurement(p, f) for p, f in enumerate(PAPER_HAMMER_HZ)])
    assert res.degrees_of_freedom == 0 and res.rms_residual_percent < 1e-6
    assert res.buckling_fraction_at_rest == pytest.approx(0.73, abs=0.01)
    jac = np.array(res.jacobian)
    # without cables f ~ sqrt(E) exactly, whatever Ec and T0
    assert jac[0] == pytest.approx([0.5, 0.0, 0.0], abs=1e-3)  # (finite differences)
    assert jac[1, 2] < -1.0  # one pair: the pretension's compression drives the frequency
    assert 1.0 < res.condition_number < 100.0
    assert [h.pairs for h in res.held_out] == [0, 1, 2]
    assert res.held_out[0].residual_percent == pytest.approx(100 * (1.191 / 1.356 - 1), abs=0.01)
    assert res.held_out_rms_percent > 5.0


def test_a_fit_with_a_parameter_held_has_a_residual_to_show(nominal):
    from flm_sim.physics.references import PAPER_ANSYS_HZ

    held = nominal.with_overrides({"cables.pretension": 2.0})
    res = calibrate(held, [Measurement(p, f) for p, f in enumerate(PAPER_ANSYS_HZ)],
                    unknowns=("E", "Ec"))
    assert set(res.fitted) == {"E", "Ec"} and res.degrees_of_freedom == 1
    assert res.rms_residual_percent > 5.0  # two parameters cannot fit the three
    assert 0.0 < res.buckling_fraction_at_rest < 0.73


@pytest.mark.parametrize("pairs", [0, 1, 2])
def test_a_measured_damping_ratio_becomes_the_links_and_is_reproduced(nominal, pairs):
    """calibrate fits damping in the twin's terms (damping.ratio, the link's own first mode
    without cables): the fitted model, in the measured configuration, has the measured ratio."""
    data = [Measurement(p, f) for p, f in ((0, 2.0), (1, 25.0), (2, 40.0))]
    res = calibrate(nominal, data, unknowns=("E", "Ec"), damping_ratio=(pairs, 0.02))
    assert res.config_overrides["damping.mode"] == "ratio"
    fitted = nominal.with_overrides({**res.config_overrides, "cables.pairs": pairs})
    assert first_mode_damping_ratio(fitted) == pytest.approx(0.02, rel=1e-3)


def test_the_fit_keeps_the_best_of_its_starts_and_names_the_other_minima(nominal):
    """With T0 held at 0 the paper's three frequencies leave two minima (23.2 % RMS, where a
    fit from nominal steel stops, and 21.4 %). Outside reference: a brute-force grid of (E, Ec)
    over four decades finds no point below the fit's best."""
    data = [Measurement(p, f) for p, f in ((0, 1.191), (1, 6.244), (2, 12.466))]
    base = nominal.with_overrides({"cables.pretension": 0.0})
    result = calibrate(base, data, ("E", "Ec"))
    assert result.rms_residual_percent == pytest.approx(21.4, abs=0.05)
    assert result.starts >= 4 and 1 <= result.starts_at_best < result.starts
    assert [round(o["rms_residual_percent"], 1) for o in result.other_minima] == [23.2]
    measured = np.array([m.frequency_hz for m in data])
    best_on_grid = min(
        float(100.0 * np.sqrt(np.mean((np.array([natural_modes(base.with_overrides(
            {"link.youngs_modulus": e, "cables.youngs_modulus": ec, "cables.pairs": m.pairs}),
            "taut", 1).frequencies_hz[0] for m in data]) / measured - 1.0) ** 2)))
        for e in np.geomspace(5e9, 5e11, 13) for ec in np.geomspace(1e9, 1e11, 13))
    assert result.rms_residual_percent <= best_on_grid + 1e-9
