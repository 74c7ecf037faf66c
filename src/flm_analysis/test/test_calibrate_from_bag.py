"""flm calibrate --from-bag against parameters it must find: the twin's bags of the `paper`
preset (E 61.4 GPa, Ec 33.4 GPa, T0 15.3 N, damping ratio 9.6e-4) with the lasers' noise, lag
and quantization, 0, 1 and 2 pairs (with one cabled configuration only, Ec and T0 trade off:
both pairs are needed), fitted from the `nominal` preset (E = Ec = 200 GPa, no
pretension): the values come back, the report says what the fit is worth, and the time-series
fit does what the frequencies alone cannot (the damping ratio)."""

from __future__ import annotations

import json
import subprocess

import pytest

from flm_common.resources import find_executable
from flm_sim.physics.config import preset
from flm_sim.twin.bag import write_scenario

FLM = find_executable("flm_analysis", "flm")
#: the twin's chain at N = 10 for the bags and the fit alike (a quarter of the time of N = 20)
SEGMENTS = 10


@pytest.fixture(scope="module")
def paper_bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp("paper_bags")
    bags = []
    for pairs, target in ((0, 10.0), (1, 45.0), (2, 45.0)):
        path = folder / f"paper{pairs}.mcap"
        write_scenario(path, {"preset": "paper", "cable_pairs": pairs, "segments": SEGMENTS,
                              "move.target_deg": target, "noise_seed": pairs,
                              "laser.resolution_m": 100e-3 / 2**16}, 3.0, 0.5)
        bags.append(path)
    return bags


def test_the_known_parameters_come_back_from_noisy_twin_bags(paper_bags):
    """E, Ec, T0 within 1 % and the damping ratio within 10 %, each within four of its
    reported uncertainties; the lasers' delay found near 0 (the twin's trigger and lasers are
    equally late); two starts, and the report of whether they agree."""
    done = subprocess.run([FLM, "calibrate", "--preset", "nominal", "--segments", str(SEGMENTS),
                           "--from-bag", *map(str, paper_bags), "--starts", "2", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    truth = preset("paper")
    expected = {"E": truth.link.youngs_modulus, "Ec": truth.cables.youngs_modulus,
                "T0": truth.cables.pretension, "zeta": truth.damping.ratio}
    for name, value in expected.items():
        fitted = result["fitted"][name]
        rel = abs(fitted / value - 1.0)
        assert rel < (0.10 if name == "zeta" else 0.01), (name, fitted, value)
        assert 100.0 * rel < 4.0 * result["uncertainty_percent"][name] + 0.05, name
    assert abs(result["delay_s"]) < 1e-3
    assert result["starts"] == 2 and 1 <= result["starts_at_best"] <= 2
    assert result["global_verdict"]
    # the start came from the frequencies flm identify found, one fundamental per bag
    assert [f["pairs"] for f in result["identified"]] == [0, 1, 2]
    assert result["identified"][0]["hz"] == pytest.approx(1.19, abs=0.01)


def test_moves_without_cables_cannot_give_the_cables(paper_bags):
    done = subprocess.run([FLM, "calibrate", "--segments", str(SEGMENTS), "--from-bag",
                           str(paper_bags[0])], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    assert "moves without cables cannot determine Ec or T0" in done.stderr
