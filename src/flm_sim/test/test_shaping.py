"""Shaped moves on the twin: the targets (nominal steel, no cables: ZV and ZVD cut the residual
tip vibration by 90 % or more, ZVD keeps 90 % with its frequency 10 % off; on the design grid,
every configuration's residual at the tip and mid-link cut by 90 % designed right and 85 % by
ZVD and EI 10 % off, or a warning that says why not), the modes they are designed for (the
residual's own, projected from the twin's state at the move's end, against the spectrum of
the residual itself), the twin engine's schedule of a shaped move, and `flm shape`."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest
from design_grid import GRID, grid_config, grid_id

from flm_common.input_shaper import ShapedMove, ShaperSpec
from flm_common.resources import find_executable
from flm_common.trajectory import Move345
from flm_sim.design.shaping import ROBUST_CUT, TARGET_CUT, residual_peak, shape_study
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import preset
from flm_sim.physics.hub_profile import HubProfile
from flm_sim.physics.modes import first_mode, natural_modes
from flm_sim.twin.core import TwinEngine, TwinSettings

#: `flm` where its command runs it: the venv's, or the colcon install's (lib/flm_analysis/)
FLM = find_executable("flm_analysis", "flm")


@pytest.fixture(scope="module")
def study():
    return shape_study(preset("nominal", {"cables.pairs": 0}))


def test_the_plain_move_leaves_the_papers_residual(study):
    # the paper's Fig. 3: 16 mm of residual vibration at the tip without cables
    assert study.plain.residual_m == pytest.approx(0.016, rel=0.05)


def test_zv_and_zvd_cut_the_residual_by_90_percent_and_zvd_keeps_it_10_percent_off(study):
    runs = {(r.kind, round(r.design_off, 6)): r for r in study.runs}
    assert runs["zv", 0.0].reduction >= 0.90 and runs["zvd", 0.0].reduction >= 0.90
    assert runs["zvd", 0.1].reduction >= 0.90 and runs["zvd", -0.1].reduction >= 0.90
    assert [m.hz for m in study.design] == [study.mode_hz]  # the bare link: its first mode
    # what each adds: half a period (ZV) or one (ZVD, EI) of the mode
    assert runs["zv", 0.0].added_s == pytest.approx(0.5 / study.mode_hz, rel=1e-3)
    assert runs["zvd", 0.0].added_s == pytest.approx(1.0 / study.mode_hz, rel=1e-3)
    assert runs["ei", 0.0].residual_m < 0.06 * study.plain.residual_m


def test_the_first_mode_is_the_one_flm_modes_reports_with_the_links_damping():
    bare = preset("nominal", {"cables.pairs": 0})
    hz, zeta = first_mode(bare)
    assert hz == pytest.approx(natural_modes(bare).frequencies_hz[0], rel=1e-12)
    # damping.ratio is defined as exactly this ratio of the bare link's first mode
    assert zeta == pytest.approx(bare.damping.ratio, rel=1e-6)
    taut = preset("nominal", {"cables.pairs": 1, "cables.pretension": 5.0})
    assert first_mode(taut)[0] == pytest.approx(natural_modes(taut).frequencies_hz[0])


def test_the_twin_integrates_the_shaped_curve():
    config = preset("nominal", {"cables.pairs": 0, "link.segments": 8})
    move = ShapedMove(Move345(0.0, math.radians(30.0), 0.6), ShaperSpec("zvd", 2.0, 0.0))
    profile = HubProfile.from_moves([(0.2, move)])
    t = np.linspace(0.0, 2.0, 401)
    assert np.allclose(np.stack(profile.sample(t)), np.stack(move.sample(t - 0.2)),
                       atol=1e-12)
    res = ChainModel(config).simulate(profile, 2.0, output_rate=200.0)
    assert np.allclose(res.hub_angle, move.sample(res.t - 0.2)[0], atol=1e-12)


def test_the_engine_schedules_a_shaped_move_and_its_trigger_over_all_of_it():
    engine = TwinEngine(preset("nominal", {"cables.pairs": 0, "link.segments": 8}),
                        TwinSettings(trigger_delay_s=0.0))
    engine.enable(True)
    move = engine.command_move(math.radians(45.0), 0.8, ShaperSpec("zv", 2.15, 0.0))
    assert isinstance(move, ShapedMove)
    rises, falls = [], []
    while engine.time < 1.5:
        chunk = engine.advance(100)
        rises += [t for t, up in chunk.trigger if up]
        falls += [t for t, up in chunk.trigger if not up]
    period = 1.0 / engine.settings.control_rate_hz
    assert len(rises) == len(falls) == 1
    assert falls[0] - rises[0] == pytest.approx(
        math.ceil(move.duration / period - 1e-9) * period, abs=1e-9)
    assert engine.reference_at(engine.time)[0] == pytest.approx(math.radians(45.0))


def test_residual_peak_is_the_first_second_after_the_move():
    t = np.linspace(0.0, 3.0, 3001)
    y = np.where(t < 2.2, 0.5, 5.0)
    assert residual_peak(t, y, 1.0) == 0.5
    assert residual_peak(t, y, 1.5) == 5.0


def test_flm_shape_reports_each_shaper_and_writes_its_figure(tmp_path):
    done = subprocess.run([FLM, "shape", "--pairs", "0", "--segments", "10",
                           "--out", str(tmp_path), "--json"], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert [s["kind"] for s in data["shapers"]] == ["zv"] * 3 + ["zvd"] * 3 + ["ei"] * 3
    assert [round(s["design_off"], 6) for s in data["shapers"][:3]] == [0.0, 0.1, -0.1]
    assert data["plain"]["residual_m"] > 10 * data["shapers"][3]["residual_m"]
    assert data["cable_state"] == "no_cables" and data["warnings"] == []
    assert data["parameters"]["move.shaper_more_hz"] == []
    assert (tmp_path / "shape.png").stat().st_size > 0
    bad = subprocess.run([FLM, "shape", "--off", "1.5"], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and "--off must be a fraction" in bad.stderr


def _spectrum_peak(t, y):
    y = y - y.mean()
    n = 1 << math.ceil(math.log2(len(y) * 32))
    spectrum = np.abs(np.fft.rfft(y * np.hanning(len(y)), n))
    freqs = np.fft.rfftfreq(n, float(np.median(np.diff(t))))
    spectrum[freqs < 0.5] = 0.0
    return float(freqs[int(np.argmax(spectrum))])


def test_the_paper_presets_tip_is_designed_for_the_mode_that_carries_it():
    """The paper preset with one pair: its tip sits near the first mode's node, and the move's
    residual there rings at the second mode (12.6 Hz, the spectrum of the twin's own residual
    over 3 s); the design takes it first, with the first mode beside it, and cuts 90 % or
    more. Designed at the first mode alone (--hz 6.24), the shapers cut ~10 %, and the study
    says so, naming the frequency to add. The mid laser sees the first mode most."""
    paper = preset("paper").with_overrides({"cables.pairs": 1})
    study = shape_study(paper)
    res = ChainModel(paper).simulate(Move345(0.0, math.radians(45.0), 1.0), 4.0)
    after = res.t > 1.0
    assert study.design[0].hz == pytest.approx(_spectrum_peak(res.t[after],
                                                              res.sensor_deflection[after, 0]),
                                               rel=5e-3)
    assert study.design[0].hz == pytest.approx(12.62, abs=0.05)
    assert [round(m.hz, 2) for m in study.design[1:]] == [6.24]
    assert min(r.reduction for r in study.runs if r.design_off == 0.0) >= 0.90
    assert study.warnings == []
    first_only = shape_study(paper, design_hz=[6.24])
    assert max(r.reduction for r in first_only.runs) < 0.3
    assert any("add --hz 12.62" in w for w in first_only.warnings)
    mid = shape_study(paper, output="mid")
    assert mid.design[0].hz == pytest.approx(6.24, abs=0.05)


#: the studies of the grid: with the paper's 180 g, every case at the tip and the cabled ones
#: at the mid laser (without cables both lasers see the one mode alike); with 60 g the tip of
#: the cabled ones with and without pretension
STUDIES = [(case, "tip") for case in GRID if case[2] == 0.18 or case[3] in (0.0, 5.0)] + \
    [(case, "mid") for case in GRID if case[1] and case[2] == 0.18]


@pytest.fixture(scope="module")
def grid_studies():
    return {(case, output): shape_study(grid_config(*case), output=output)
            for case, output in STUDIES}


@pytest.mark.parametrize(("case", "output"), STUDIES,
                         ids=[f"{grid_id(c)}-{o}" for c, o in STUDIES])
def test_every_configuration_meets_the_targets_or_says_why_not(case, output, grid_studies):
    """The issue's targets on the design grid: every shaper designed for the residual's modes
    cuts 90 %; ZVD and EI keep 85 % with every frequency 10 % above or below. Where the
    configuration misses them (a cable slackening in the move at 1 N; the paper preset's pair
    at 20 N, 94 % of its buckling load), the study warns, naming that cause, and only there."""
    study = grid_studies[case, output]
    exact = [r.reduction for r in study.runs if r.design_off == 0.0]
    robust = [r.reduction for r in study.runs if r.kind in ("zvd", "ei") and r.design_off]
    met = min(exact) >= TARGET_CUT and min(robust) >= ROBUST_CUT
    nonlinear = study.state.state in ("slack_in_move", "partly_slack") or \
        study.state.buckling_fraction > 0.9
    if met:
        assert study.warnings == [], study.warnings
    else:
        assert nonlinear, (study.state.describe(), exact, robust)
        assert len(study.warnings) == 1 and "target missed" in study.warnings[0]
        cause = "goes slack" if study.state.state != "taut" else "near buckling"
        assert cause in study.warnings[0]
    if not nonlinear:
        assert met, (exact, robust)
    # what each shaper adds: the delays of its modes, half a damped period each (ZV) or one
    for r in study.runs:
        periods = sum(1.0 / (hz * math.sqrt(1.0 - m.zeta**2))
                      for hz, m in zip(r.design_hz, study.design, strict=True))
        assert r.added_s == pytest.approx(periods * (0.5 if r.kind == "zv" else 1.0),
                                          rel=1e-3)
