"""Shaped moves on the twin: the issue's targets (nominal steel, no cables: ZV and ZVD cut the
residual tip vibration by 90 % or more, ZVD keeps 90 % with its frequency 10 % off), the first
mode they are designed for, the twin engine's schedule of a shaped move, and `flm shape`."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from flm_common.input_shaper import ShapedMove, ShaperSpec
from flm_common.resources import find_executable
from flm_common.trajectory import Move345
from flm_sim.design.shaping import residual_peak, shape_study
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
    assert study.plain.residual_tip_m == pytest.approx(0.016, rel=0.05)


def test_zv_and_zvd_cut_the_residual_by_90_percent_and_zvd_keeps_it_10_percent_off(study):
    runs = {(r.kind, round(r.design_off, 6)): r for r in study.runs}
    assert runs["zv", 0.0].reduction >= 0.90 and runs["zvd", 0.0].reduction >= 0.90
    assert runs["zvd", 0.1].reduction >= 0.90
    # what each adds: half a period (ZV) or one (ZVD, EI) of the mode
    assert runs["zv", 0.0].added_s == pytest.approx(0.5 / study.mode_hz, rel=1e-3)
    assert runs["zvd", 0.0].added_s == pytest.approx(1.0 / study.mode_hz, rel=1e-3)
    assert runs["ei", 0.0].residual_tip_m < 0.06 * study.plain.residual_tip_m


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
    assert [s["kind"] for s in data["shapers"]] == ["zv", "zv", "zvd", "zvd", "ei", "ei"]
    assert [round(s["design_off"], 6) for s in data["shapers"][:2]] == [0.0, 0.1]
    assert data["plain"]["residual_tip_m"] > 10 * data["shapers"][2]["residual_tip_m"]
    assert (tmp_path / "shape.png").stat().st_size > 0
    bad = subprocess.run([FLM, "shape", "--off", "1.5"], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and "--off must be a fraction" in bad.stderr


def test_a_residual_the_first_mode_does_not_carry_is_warned_of():
    """The paper preset with one pair: its tip sits near the first mode's node, and the move's
    residual rings at the second mode (12.6 Hz); shapers designed at the first (6.24 Hz) cut
    little, and flm shape says so, naming the frequency to design at. The bare link's residual
    is its first mode: no warning."""
    from flm_sim.design.shaping import shape_lines, shape_summary

    paper = shape_study(preset("paper").with_overrides({"cables.pairs": 1}), off=0.1)
    assert paper.residual_hz == pytest.approx(12.6, abs=0.2)
    assert paper.warning is not None and f"--hz {paper.residual_hz:.2f}" in paper.warning
    assert any(line.startswith("  warning:") for line in shape_lines(shape_summary(paper)))
    bare = shape_study(preset("nominal").with_overrides({"cables.pairs": 0}), off=0.1)
    assert bare.warning is None
    assert bare.residual_hz == pytest.approx(bare.mode_hz, rel=0.05)
