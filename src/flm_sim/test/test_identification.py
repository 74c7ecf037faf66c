"""flm identify (flm_sim.design.identification) against what it identifies: a sum of damped
sinusoids of known modes with the lasers' noise and the DAQ's quantization (the outside
reference: the modes are given, not a model's); the twin's own bags (its modes and damping
from its linearization, the cable state's variant) with its laser model's noise, lag and 16-bit
quantization; the identified model's lasers against a move it was not fitted to, next to the
ceiling the lasers' noise leaves; and the command as a user meets it (two bags, a bag without
joint_states)."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from flm_common import contract
from flm_common.resources import find_executable
from flm_sim.design.identification import (
    Record,
    decay_of,
    free_decay_modes,
    modal_model,
    record_of,
)

FLM = find_executable("flm_analysis", "flm")
#: the lasers' noise (ILD1402 unaveraged: 12 um) and the DAQ's step (16 bits over 100 mm: 1.5 um)
NOISE_M = 12e-6
STEP_M = 100e-3 / 2**16

#: (Hz, damping ratio, tip amplitude [m], mid amplitude [m], phase [rad]) of a link-like decay
KNOWN = [(1.191, 0.00096, 5e-3, 2e-3, 0.3), (12.62, 0.0014, 80e-6, 12e-6, 1.1),
         (31.5, 0.006, 40e-6, 35e-6, -0.7)]


def _sum_of_modes(modes, seconds=4.0, rate=1000.0, seed=0):
    t = np.arange(0.0, seconds, 1.0 / rate)
    y = np.zeros((2, len(t)))
    for hz, zeta, tip, mid, phase in modes:
        w = 2 * math.pi * hz
        decay = np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta**2) * t + phase)
        y[0] += tip * decay
        y[1] += mid * decay
    y += np.random.default_rng(seed).normal(0.0, NOISE_M, y.shape)
    return t, np.round(y / STEP_M) * STEP_M


@pytest.mark.parametrize("seed", [0, 1])
def test_known_modes_come_back_with_honest_uncertainties(seed):
    """Every given mode within 0.5 % in frequency, 15 % in damping and 5 % in amplitude, each
    estimate within four of its own reported standard deviations, and no other mode."""
    t, y = _sum_of_modes(KNOWN, seed=seed)
    found = free_decay_modes(t, y)
    assert len(found) == len(KNOWN), [(m.hz, m.zeta) for m in found]
    for hz, zeta, tip, mid, _ in KNOWN:
        m = min(found, key=lambda f: abs(f.hz - hz))
        assert m.hz == pytest.approx(hz, rel=5e-3)
        assert m.zeta == pytest.approx(zeta, rel=0.15)
        assert m.amplitude_m["tip"] == pytest.approx(tip, rel=0.05)
        assert abs(m.hz - hz) < 4 * m.hz_std + 1e-6 * hz
        assert abs(m.zeta - zeta) < 4 * m.zeta_std + 0.02 * zeta
        assert abs(m.amplitude_m["mid"] - mid) < 4 * m.amplitude_std_m["mid"] + 0.02 * mid


def test_noise_alone_has_no_mode():
    t, y = _sum_of_modes([], seed=4)
    assert free_decay_modes(t, y) == []


def test_bad_decays_are_refused_with_the_reason():
    t, y = _sum_of_modes(KNOWN[:1])
    with pytest.raises(ValueError, match=r"\(2, len\(t\)\)"):
        free_decay_modes(t, y[:1])
    y[0, 10] = math.nan
    with pytest.raises(ValueError, match="finite samples"):
        free_decay_modes(t, y)


def _twin_bag(tmp_path, name, pairs, target_deg=45.0, seed=0, seconds=6.0, **more):
    """A bag of the twin node's topics (flm simulate --bag): the move at 0.5 s, ``seconds`` in
    all, the laser model's noise, lag and 1.5 kHz update, quantized as a 16-bit DAQ would."""
    from flm_sim.twin.bag import write_scenario

    path = tmp_path / f"{name}.mcap"
    write_scenario(path, {"preset": name.split("-")[0], "cable_pairs": pairs,
                          "move.target_deg": target_deg, "noise_seed": seed,
                          "laser.resolution_m": STEP_M, **more}, seconds, 0.5)
    return path


@pytest.fixture(scope="module")
def paper_one_pair(tmp_path_factory):
    """The paper preset with one pair: the 45 deg move's bag and a 30 deg one's (another noise
    seed), shared by the tests of the model, the command and the design from a bag."""
    folder = tmp_path_factory.mktemp("paper_one_pair")
    return (_twin_bag(folder, "paper", 1), _twin_bag(folder, "paper-b", 1, target_deg=30.0,
                                                     seed=3))


def _without(path, source, dropped):
    """A copy of the bag ``source`` without the topic ``dropped`` (its contract name)."""
    from flm_common.bag.reader import open_bag
    from flm_common.bag.writer import BagWriter, qualified

    bag = open_bag(source)
    specs = [(spec, qualified(spec.name, contract.NAMESPACE)) for spec in
             [*contract.TOPICS, *contract.VIEW_TOPICS] if spec.name != dropped]
    specs = [(spec, name) for spec, name in specs if name in bag.topics]
    raws = bag.raw_many([name for _, name in specs])
    rows = sorted((int(ts), i, bytes(data)) for i, (_, name) in enumerate(specs)
                  for ts, data in zip(*raws[name], strict=True))
    with BagWriter(path, specs, custom_data=dict(bag.custom_data)) as writer:
        writer.write_many(rows)
    return path


def _record(path):
    from flm_common.bag.moves import load_run

    return record_of(load_run(path))


@pytest.mark.parametrize(("preset_name", "pairs"),
                         [("paper", 0), ("paper", 1), ("paper", 2), ("nominal", 1)])
def test_the_twins_bags_give_back_its_own_modes(tmp_path, preset_name, pairs):
    """From the twin's bag: each mode that carries a tenth of the residual at a laser, with an
    amplitude there of at least the lasers' noise (the twin's own modes,
    flm_sim.design.residual_modes: its linearization in the cable state's variant, projected
    from its state at the move's end) within 0.5 % in frequency and 15 % in damping ratio.
    The paper preset without cables swings 127 mm at the tip after 45 deg, beyond the lasers'
    +-50 mm (flm identify refuses that bag: test below); it moves 10 deg here."""
    from flm_common.trajectory import Move345
    from flm_sim.design.residual_modes import residual_modes
    from flm_sim.physics.config import preset

    target = 10.0 if (preset_name, pairs) == ("paper", 0) else 45.0
    config = preset(preset_name, {"cables.pairs": pairs})
    # the modes alone are held to the twin's here (their uncertainties, above): fewer draws
    found = free_decay_modes(*decay_of(_record(_twin_bag(tmp_path, preset_name, pairs,
                                                         target_deg=target))), draws=4)
    move = Move345(0.0, math.radians(target), 1.0)
    twin = {output: residual_modes(config, move, output) for output in ("tip", "mid")}
    wanted = {round(m.hz, 3): m for modes in twin.values() for m in modes
              if m.share >= 0.1 and m.amplitude_m >= NOISE_M}
    assert wanted
    for mode in wanted.values():
        m = min(found, key=lambda f: abs(f.hz - mode.hz))
        assert m.hz == pytest.approx(mode.hz, rel=5e-3), (mode.hz, [f.hz for f in found])
        assert m.zeta == pytest.approx(mode.zeta, rel=0.15), (mode.hz, m.zeta, mode.zeta)


def test_the_model_predicts_a_move_it_was_not_fitted_to(paper_one_pair):
    """The paper preset with one pair: fitted on the 45 deg move, run on the hub angle of a
    30 deg one: its lasers within 2 points of the VAF the lasers' noise allows there."""
    fit_on, other = (_record(path) for path in paper_one_pair)
    modes = free_decay_modes(*decay_of(fit_on), draws=4)
    model = modal_model(modes, fit_on, [other])
    judged = model.scores[1]
    assert not judged.fitted_to
    for laser in ("tip", "mid"):
        assert judged.vaf[laser] > judged.vaf_ceiling[laser] - 0.02, (laser, judged)
        assert judged.vaf_ceiling[laser] > 0.9
    # the model is what the realization says it is: its poles are the modes' (and the
    # residual flexibility's), discrete at the lasers' step
    poles = np.log(np.linalg.eigvals(model.a).astype(complex)) / model.dt
    hz = sorted(np.abs(poles[poles.imag > 0]) / (2 * math.pi))
    assert hz == pytest.approx(sorted(m.hz for m in model.modes), rel=1e-6)


def test_the_model_of_a_record_needs_modes():
    record = Record(np.arange(10) * 1e-3, np.zeros(10), np.zeros((2, 10)), 0.005)
    with pytest.raises(ValueError, match="no modes"):
        modal_model([], record)


def test_flm_identify_on_two_bags_and_on_a_bag_it_cannot_use(tmp_path, paper_one_pair):
    """As a user runs it: two bags, JSON, the model's files; a bag without joint_states, or
    whose lasers went out of range, is refused naming what is missing."""
    import scipy.io

    a, b = paper_one_pair
    done = subprocess.run([FLM, "identify", str(a), str(b), "--out", str(tmp_path / "id"),
                           "--json"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert [r["name"] for r in data["records"]] == ["paper.mcap move 0", "paper-b.mcap move 0"]
    assert [s["fitted_to"] for s in data["model"]["scores"]] == [True, False]
    mat = scipy.io.loadmat(tmp_path / "id" / "model.mat")
    assert mat["A"].shape == (6, 6) and float(mat["dt"].squeeze()) == pytest.approx(1e-3)
    from flm_sim.commands.identify import identified, identify_result, identify_text

    one = identify_text(identify_result(*identified([a]), tmp_path / "one"))
    assert "every record was fitted on" in one

    # what cannot be identified is one error line (CliError: flm's exit 2, test_cli's rule)
    from flm_common.cli_support import CliError

    bad = _without(tmp_path / "nojoints.mcap", a, contract.TOPIC_JOINT_STATES.name)
    with pytest.raises(CliError, match="no joint_states"):
        identified([bad])
    # the bare paper link after 45 deg swings past the lasers' range: refused, saying so
    with pytest.raises(CliError, match="out of range, or unplugged"):
        identified([_twin_bag(tmp_path, "paper-far", 0, seconds=2.5)])


def test_shapers_designed_from_a_bag_cut_the_plants_own_residual(tmp_path, paper_one_pair):
    """flm shape --from-bag, held against the plant it designs for: the modes identified from
    the twin's bag (the paper preset, one pair: the tip's 12.6 Hz with the 6.24 Hz beside
    it), the shapers it prints run on the twin's chain itself, each cutting the residual at the
    tip by 90 % or more; and the same design through `flm shape --from-bag`."""
    from flm_common.input_shaper import ShaperSpec, shaped
    from flm_common.trajectory import Move345
    from flm_sim.design.shaping import residual_peak, shape_study_on_model
    from flm_sim.physics.chain import ChainModel
    from flm_sim.physics.config import preset

    record = _record(paper_one_pair[0])
    model = modal_model(free_decay_modes(*decay_of(record), draws=4), record)
    study = shape_study_on_model(model)
    assert [round(m.hz, 1) for m in study.design] == [12.6, 6.2]
    twin = ChainModel(preset("paper", {"cables.pairs": 1}))
    base = Move345(0.0, math.radians(45.0), 1.0)

    def residual(spec):
        move = shaped(base, spec)
        res = twin.simulate(move, move.duration + 1.0)
        return residual_peak(res.t, res.sensor_deflection[:, 0], move.duration)

    plain = residual(None)
    first, *more = study.design
    for kind in ("zv", "zvd", "ei"):
        spec = ShaperSpec(kind, first.hz, first.zeta, tuple((m.hz, m.zeta) for m in more))
        assert 1.0 - residual(spec) / plain >= 0.90, kind
    done = subprocess.run([FLM, "shape", "--from-bag", str(paper_one_pair[0]), "--json",
                           "--out", str(tmp_path / "shape")], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["cable_state"] == "identified"
    assert [round(m["hz"], 1) for m in data["design"]] == [12.6, 6.2]
