"""`make demo`'s job end to end: `flm demo` writes the paper's study on the twin."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flm_sim.physics.references import PAPER_ANSYS_HZ

sys.path.insert(0, str(Path(__file__).parent))
from bag_readers import read_by_others


@pytest.mark.slow
def test_flm_demo_writes_the_study(tmp_path):
    out = tmp_path / "out"
    done = subprocess.run([shutil.which("flm"), "demo", "--out", str(out)], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    report = (out / "report.md").read_text()
    for fig in ("fig3", "fig4", "fig5", "fig6", "fig9", "fig11", "fig13", "fig15",
                "second_pair"):
        names = [p.name for p in (out / "figures").glob(f"{fig}_*.png")]
        assert len(names) == 1, fig
        assert f"figures/{names[0]}" in report
        assert (out / "figures" / names[0]).stat().st_size > 10_000
    assert f"{PAPER_ANSYS_HZ[1]:.3f}" in report
    study = json.loads((out / "study.json").read_text())
    # the paper's claims, as the twin reproduces them: a pair cuts the tip deflection, the
    # second pair cuts the mid-link deflection, the calibrated preset hits the ANSYS values
    runs = study["runs"]
    assert runs["pairs1_payload180g"]["peak_tip_mm"] < 0.01 * runs["pairs0_payload180g"][
        "peak_tip_mm"]
    assert runs["pairs2_payload180g"]["peak_mid_mm"] < 0.2 * runs["pairs1_payload180g"][
        "peak_mid_mm"]
    assert [f[0] for f in study["frequencies_hz"]["paper"]] == pytest.approx(PAPER_ANSYS_HZ,
                                                                            rel=1e-6)
    # the second pair swept from 0.05 to 0.45 m with 0.293 l: every position raises the
    # buckling load above one pair's (the paper's rule printed as its claim, judged)
    sweep = study["second_pair_sweep"]
    assert sweep[0]["x_m"] == 0.05 and len(sweep) == 10
    one_pair = study["buckling"]["chain_one_pair_n"]
    assert all(r["critical_load_n"] > one_pair for r in sweep)
    assert "the paper's rule does not hold here" in report
    # the paper preset's fit says it is exact by construction, near buckling at rest
    fit = study["calibration"][0]
    assert fit["degrees_of_freedom"] == 0 and 0.7 < fit["buckling_fraction_at_rest"] < 0.76
    assert all(r["rms_ansys_percent"] > 1.0 for r in study["calibration"][1:])
    assert "What flm does not model" in report
    # the 0.01 N s blow's energy over 10 s, undamped, within 1e-5 with the
    # projection for 0, 1 and 2 pairs (two pairs walked to 6.7e-5 without it)
    energy = study["energy"]
    assert [e["pairs"] for e in energy] == [0, 1, 2]
    assert all(e["projected"] < 1e-5 for e in energy) and energy[2]["plain"] > 1e-5
    assert "## Energy of a free vibration" in report
    data = np.load(out / "runs" / "pairs1_payload180g.npz")
    assert data["t"][-1] == pytest.approx(2.0)
    # its bags, as others read them, never at ROS's unset time 0 (they start at the wall time
    # of their run)
    bags = sorted(p.parent for p in (out / "bags").glob("*/metadata.yaml"))
    assert bags
    for bag in bags:
        read_by_others(bag)


def test_flm_demo_reports_an_unwritable_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    done = subprocess.run([shutil.which("flm"), "demo", "--out", str(blocker / "out")],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 2
    assert "cannot write under" in done.stderr and "Traceback" not in done.stderr
