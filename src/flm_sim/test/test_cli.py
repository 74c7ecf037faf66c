"""The twin's flm subcommands as a user runs them: output, JSON, and one-line errors."""

import json
import shutil
import subprocess

import numpy as np
import pytest
import yaml

from flm_common.resources import find_executable
from flm_sim.design.calibration import Measurement, calibrate
from flm_sim.design.presets_file import write_calibrated_preset
from flm_sim.physics.config import load_presets, preset, presets_path

#: `flm` where its command runs it: the venv's, or the colcon install's (lib/flm_analysis/)
FLM = find_executable("flm_analysis", "flm")


def flm(*args):
    return subprocess.run([FLM, *args], capture_output=True, text=True,
                          timeout=300)


def test_modes_text_lists_the_papers_values():
    done = flm("modes", "--segments", "10")
    assert done.returncode == 0, done.stderr
    assert "ANSYS" in done.stdout and "6.244" in done.stdout and "one_cable" in done.stdout


def test_modes_json_with_convergence():
    done = flm("modes", "--pairs", "1", "--variant", "taut", "--convergence", "--json")
    data = json.loads(done.stdout)
    assert data["cases"][0]["frequencies_hz"][0] == pytest.approx(20.548, rel=1e-3)
    assert [r["segments"] for r in data["convergence"]["1_pairs"]] == [5, 10, 20, 40, 80]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["modes", "--set", "link.segments=1"], "link.segments must be an integer"),
        (["modes", "--set", "nonsense"], "--set takes KEY=VALUE"),
        (["modes", "--preset", "soft"], "unknown preset"),
        (["calibrate"], "give measured frequencies"),
        (["calibrate", "--freq", "1:abc"], "--freq takes PAIRS:VALUE"),
        (["calibrate", "--freq", "5:2.0"], "pairs must be 0, 1 or 2"),
        (["calibrate", "--freq", "0:2.0", "--unknowns", "E", "Ec"], "cannot determine"),
        (["simulate", "--out", "x.npz", "--t-end", "-1"], "--t-end must be > 0"),
        (["simulate", "--out", "x.npz", "--duration", "0"], "duration must be finite"),
        (["buckling", "--second-pair-x", "0.7", "--pairs", "2"], "inside the link"),
    ],
)
def test_bad_input_is_one_line_and_status_2(args, message):
    done = flm(*args)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr


def test_buckling_reports_the_margin_and_the_thresholds():
    done = flm("buckling")
    assert done.returncode == 0, done.stderr
    assert "20.19 EI/l^2" in done.stdout and "margin" in done.stdout and "0.293 l" in done.stdout
    data = json.loads(flm("buckling", "--json", "--pairs", "0").stdout)
    assert data["compression"] is None
    assert data["critical_loads"]["exact_fixed_pinned_n"] == pytest.approx(136.3, rel=1e-3)


def test_attach_suggests_a_point_inside_the_link():
    data = json.loads(flm("attach", "--json").stdout)
    assert 0.25 < data["suggested_x_m"] < 0.45
    assert data["clamped_pinned_x_m"] == pytest.approx(0.2904, abs=1e-3)
    assert data["paper_x_m"] == 0.3


def test_simulate_writes_a_numpy_file(tmp_path):
    out = tmp_path / "run.npz"
    done = flm("simulate", "--pairs", "0", "--t-end", "1.5", "--rate", "500", "--out", str(out),
               "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["peak_tip_deflection_m"] == pytest.approx(0.023, rel=0.05)
    data = np.load(out)
    assert data["t"].shape == (751,)
    assert data["sensor_deflection"].shape == (751, 2)
    assert json.loads(str(data["config_json"]))["cables"]["pairs"] == 0


def test_calibrate_paper_json():
    data = json.loads(flm("calibrate", "--paper", "--json").stdout)
    assert data["fitted"]["E"] == pytest.approx(61.37e9, rel=1e-3)
    assert max(abs(r) for r in data["residuals_percent"]) < 1e-4


def test_written_preset_loads_and_records_its_fit(tmp_path):
    path = tmp_path / "presets.yaml"
    shutil.copy(presets_path(), path)
    data = [Measurement(0, 1.8), Measurement(1, 15.0)]
    result = calibrate(preset("nominal"), data, ["E", "Ec"])
    write_calibrated_preset("mine", "nominal", data, result, "taut", path=path)
    entry = load_presets(path)["mine"]
    assert entry["link"]["youngs_modulus"] == pytest.approx(result.fitted["E"])
    assert entry["calibration"]["measured"] == [{"pairs": 0, "frequency_hz": 1.8},
                                                {"pairs": 1, "frequency_hz": 15.0}]
    assert "nominal" in yaml.safe_load(path.read_text())["presets"]


def test_buckling_moves_the_second_pair_in_the_chain_and_judges_the_papers_rule():
    loads = {}
    for x in ("0.1", "0.3"):
        done = flm("buckling", "--json", "--pairs", "2", "--second-pair-x", x)
        assert done.returncode == 0, done.stderr
        loads[x] = json.loads(done.stdout)["critical_loads"]["chain_with_cables_n"]
    assert loads["0.1"] == pytest.approx(184.9, rel=0.01)  # the beam FE: 188 N
    assert loads["0.3"] == pytest.approx(391.4, rel=0.01)  # the beam FE: 397 N
    text = flm("buckling", "--pairs", "2", "--second-pair-x", "0.1").stdout
    assert "the paper says it does not raise it" in text
    assert "verdict: the paper's rule does not hold here" in text
    paper = flm("buckling", "--preset", "paper", "--pairs", "1").stdout
    assert "1.36x" in paper and "lower cables.pretension" in paper
