"""flm compare and flm info on bags with known contents, and on every kind of bad bag."""

import json
import math
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from flm_analysis.run_metrics import metrics
from flm_common.bag.moves import load_run

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from synthetic_bags import write_run


def flm(*args, check=True):
    done = subprocess.run([shutil.which("flm"), *map(str, args)], capture_output=True,
                          text=True, timeout=120)
    assert "Traceback" not in done.stderr, done.stderr
    if check:
        assert done.returncode == 0, done.stderr
    return done


@pytest.mark.parametrize(("peak", "residual", "freq", "zeta"), [
    (0.004, 0.002, 5.0, 0.02), (0.010, 0.001, 12.0, 0.05), (0.002, 0.0015, 3.0, 0.01)])
def test_metrics_recover_known_deflection_frequency_and_damping(tmp_path, peak, residual,
                                                                freq, zeta):
    w = 2 * math.pi * freq
    settle = max(math.log(residual / (0.05 * peak)) / (zeta * w), 0.0)
    write_run(tmp_path / "run", peak=peak, residual=residual, freq=freq, zeta=zeta,
              duration_s=2.0 + settle + 1.5)
    m = metrics(load_run(tmp_path / "run"))
    assert m.peak_mm["tip"] == pytest.approx(1e3 * peak, rel=0.01)
    assert m.peak_mm["mid"] == pytest.approx(0.5e3 * peak, rel=0.01)
    assert m.rms_mm["tip"] == pytest.approx(1e3 * peak / math.sqrt(2), rel=0.01)
    # the residual's first extremum, a quarter period after the move
    first = residual * math.exp(-zeta * w / (4 * freq))
    assert m.residual_mm["tip"] == pytest.approx(1e3 * first, rel=0.02)
    assert m.frequency_hz == pytest.approx(freq, rel=0.02)
    assert m.damping_ratio == pytest.approx(zeta, rel=0.15)
    assert m.move_s == pytest.approx(1.0)
    assert m.tracking_error_deg == pytest.approx(0.0, abs=1e-9)
    # settling: the envelope residual e^(-zeta w t) falls below 5 % of the peak, seen at the
    # last extremum above it (within half a period)
    assert settle - 0.5 / freq - 0.02 <= m.settling_s["tip"] <= settle + 0.02


def test_flm_compare_writes_a_table_report_figure_and_json(tmp_path):
    write_run(tmp_path / "a", peak=0.004)
    write_run(tmp_path / "b", peak=0.005)
    out = tmp_path / "cmp"
    done = flm("compare", tmp_path / "a", tmp_path / "b", "--out", out)
    assert "peak tip mm" in done.stdout and "4.000" in done.stdout and "5.000" in done.stdout
    result = json.loads((out / "compare.json").read_text())
    assert result["differences_vs_first"][0]["peak_tip_diff_pct"] == pytest.approx(25, rel=0.01)
    assert (out / "compare.png").stat().st_size > 10_000
    assert "![compare](compare.png)" in (out / "report.md").read_text()
    assert result["runs"][0]["config"] == {"run.notes": "synthetic"}


def test_flm_info_lists_topics_counts_rates_and_the_configuration(tmp_path):
    write_run(tmp_path / "a")
    done = flm("info", tmp_path / "a")
    assert "laser/tip" in done.stdout and "1000.0 Hz" in done.stdout and "5000" in done.stdout
    assert "run.notes: synthetic" in done.stdout
    info = json.loads(flm("info", tmp_path / "a", "--json").stdout)
    assert {t["topic"]: t["count"] for t in info["topics"]}["trigger"] == 2


def test_flm_info_rates_a_daqs_bursts_by_their_stamps(tmp_path):
    # the daq node publishes each burst of samples as it arrives (20 at once here): the rate
    # and the gaps a user wants are the samples', not the bursts'
    write_run(tmp_path / "a", burst_s=0.02)
    info = json.loads(flm("info", tmp_path / "a", "--json").stdout)
    tip = next(t for t in info["topics"] if t["topic"] == "laser/tip")
    assert tip["rate_from"] == "header"
    assert tip["rate_hz"] == pytest.approx(1000.0, rel=1e-3)
    assert tip["gaps"] == 0 and tip["largest_gap_s"] == pytest.approx(1e-3, rel=1e-3)


def test_a_bag_cut_short_is_analysed_up_to_its_end(tmp_path, monkeypatch):
    from flm_common.bag import mcap_writer as mcap_bag

    monkeypatch.setattr(mcap_bag, "CHUNK_BYTES", 32_000)  # the recorder's 0.5 s chunks
    write_run(tmp_path / "a", duration_s=5.0)
    mcap = tmp_path / "a" / "a.mcap"
    data = mcap.read_bytes()
    (tmp_path / "a" / "metadata.yaml").unlink()
    mcap.write_bytes(data[:int(len(data) * 0.7)])  # as a killed writer leaves it
    m = metrics(load_run(tmp_path / "a"))
    assert m.peak_mm["tip"] == pytest.approx(4.0, rel=0.01)
    done = flm("info", tmp_path / "a")
    assert "cut short" in done.stdout


@pytest.mark.fault_drill
def test_a_damaged_chunk_is_found_by_its_crc_reported_and_the_rest_read(tmp_path,
                                                                      monkeypatch):
    """flm wrote chunk CRCs as 0, so 20 flipped bits changed 17 messages
    silently. The CRCs are now written (held against the mcap package's reader, the other
    side, which refuses the damaged file) and checked on read."""
    import random

    from mcap.reader import make_reader

    from flm_common.bag import mcap_writer as mcap_bag
    from flm_common.bag.reader import mcap_chunks

    monkeypatch.setattr(mcap_bag, "CHUNK_BYTES", 32_000)
    write_run(tmp_path / "a", duration_s=5.0)
    mcap = tmp_path / "a" / "a.mcap"
    with mcap.open("rb") as f:  # whole, it passes the mcap package's CRC checks
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) > 5000
    data = bytearray(mcap.read_bytes())
    chunks = list(mcap_chunks(bytes(data)))
    assert len(chunks) > 4 and all(crc for _, crc, _, _, _ in chunks)
    _, _, start, end, _ = chunks[-2]  # after the move: the run is still whole without it
    rng = random.Random(0)
    for i in rng.sample(range(start, end), 20):
        data[i] ^= 1 << rng.randrange(8)
    mcap.write_bytes(bytes(data))
    with mcap.open("rb") as f, pytest.raises(Exception, match=r"(?i)crc"):
        sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    info = flm("info", tmp_path / "a")
    assert "damaged (CRC mismatch): left out" in info.stdout
    done = flm("compare", tmp_path / "a", "--out", tmp_path / "o")
    assert "warning:" in done.stdout and "damaged" in done.stdout
    m = metrics(load_run(tmp_path / "a"))
    assert m.peak_mm["tip"] == pytest.approx(4.0, rel=0.01)


@pytest.mark.parametrize("fraction", [0.1, 0.5])
@pytest.mark.fault_drill
def test_a_bag_cut_before_its_first_whole_chunk_is_one_line_and_exit_2(tmp_path, fraction):
    """flm info and flm compare crashed (ValueError, KeyError 'range') on
    an MCAP file cut at 10 % and 50 % of one chunk: nothing readable in it."""
    write_run(tmp_path / "a", duration_s=2.0)  # one chunk
    mcap = tmp_path / "a" / "a.mcap"
    data = mcap.read_bytes()
    (tmp_path / "a" / "metadata.yaml").unlink()
    mcap.write_bytes(data[:int(len(data) * fraction)])
    for command in (("info", tmp_path / "a"), ("compare", tmp_path / "a", "--out",
                                                tmp_path / "o")):
        done = flm(*command, check=False)
        assert done.returncode == 2, done.stderr
        assert done.stderr.strip().count("\n") == 0 and "no readable message" in done.stderr
        assert "Traceback" not in done.stderr


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"skip": ("laser/mid",)}, "no laser/mid topic"),
    ({"skip": ("trigger",)}, "no trigger topic"),
    ({"edges": []}, "no rising trigger edge"),
    ({"edges": [(1.0, True), (1.5, True), (2.0, False)]}, "two rising edges"),
    ({"edges": [(1.0, True)]}, "the bag ends during the move"),
    ({"rate_mid": 500.0}, "mismatched rates"),
])
def test_bad_bags_give_a_clear_message_and_a_nonzero_exit(tmp_path, kwargs, message):
    write_run(tmp_path / "bad", **kwargs)
    done = flm("compare", tmp_path / "bad", "--out", tmp_path / "o", check=False)
    assert done.returncode == 2
    assert message in done.stderr and str(tmp_path / "bad") in done.stderr


def test_corrupt_and_missing_bags_are_clear_errors(tmp_path):
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(np.random.default_rng(0).bytes(5000))
    for bag, message in ((tmp_path / "junk", "not an MCAP file"),
                         (tmp_path / "nothing", "no such bag")):
        done = flm("compare", bag, check=False)
        assert done.returncode == 2 and message in done.stderr


def test_a_bag_recorded_by_ros2_bag_with_other_qos_and_names_is_analysed_the_same(tmp_path):
    write_run(tmp_path / "reliable")
    write_run(tmp_path / "best_effort", best_effort=True, namespace="flm")
    a, b = (metrics(load_run(tmp_path / n)) for n in ("reliable", "best_effort"))
    assert a.peak_mm == b.peak_mm and a.frequency_hz == b.frequency_hz
    info = json.loads(flm("info", tmp_path / "best_effort", "--json").stdout)
    assert "/flm/laser/tip" in [t["topic"] for t in info["topics"]]


def test_compare_against_the_twin_runs_the_bags_own_move(tmp_path):
    flm("simulate", "--bag", tmp_path / "twin_bag", "--t-end", "3", "--pairs", "0",
        "--payload", "0.12")
    done = flm("compare", tmp_path / "twin_bag", "--against-twin", "--out", tmp_path / "o",
               "--json")
    result = json.loads(done.stdout)
    recorded, twin = result["runs"]
    assert twin["name"] == "twin(twin_bag)"
    # the bag stores the twin's parameters (0 pairs, 120 g): the same run again
    assert twin["peak_mm"]["tip"] == pytest.approx(recorded["peak_mm"]["tip"], rel=1e-6)
    assert twin["move_s"] == pytest.approx(recorded["move_s"], abs=1e-3)


def test_against_the_twin_refuses_a_bag_that_does_not_say_its_set_up(tmp_path):
    """no set-up stored and none given is one line naming what to give, never a
    twin of the preset's defaults; given on the command line, it is used."""
    write_run(tmp_path / "bag", duration_s=4.0)  # a bag with no set-up
    done = flm("compare", tmp_path / "bag", "--against-twin", "--out", tmp_path / "o",
               check=False)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "says nothing of how the rig was set up" in done.stderr
    assert "--setup FILE" in done.stderr and "--pairs N and --payload KG" in done.stderr
    assert not (tmp_path / "o" / "twin").exists()  # no twin ran
    half = flm("compare", tmp_path / "bag", "--against-twin", "--pairs", "1", "--out",
               tmp_path / "o", check=False)
    assert half.returncode == 2 and "does not say payload_kg" in half.stderr
    setup = tmp_path / "setup.yaml"
    setup.write_text("cable_pairs: 0\npayload_kg: 0.12\n")
    for given in (["--setup", setup], ["--pairs", "0", "--payload", "0.12"]):
        done = flm("compare", tmp_path / "bag", "--against-twin", *given, "--json", "--out",
                   tmp_path / "o")
        twin_config = json.loads(done.stdout)["runs"][1]["config"]
        assert json.loads(twin_config["node.twin"])["cable_pairs"] == 0
        assert json.loads(twin_config["node.twin"])["payload_kg"] == 0.12
    lone = flm("compare", tmp_path / "bag", "--pairs", "0", check=False)
    assert lone.returncode == 2 and "use them with --against-twin" in lone.stderr


@pytest.mark.parametrize("namespace", ["", "flm"])  # relative names (older bags), /flm/...
def test_calibrate_from_bags_measures_and_fits_the_frequency(tmp_path, namespace):
    write_run(tmp_path / "hammer", freq=6.66, zeta=0.01, residual=0.003, duration_s=8.0,
              namespace=namespace)
    done = flm("calibrate", "--bags", tmp_path / "hammer", "--bag-pairs", "1",
               "--unknowns", "Ec")
    measured = float(re.search(r"1 pair\(s\), ([0-9.]+) Hz", done.stdout).group(1))
    assert measured == pytest.approx(6.66, rel=0.005)
    assert "+0.0000 %" in done.stdout or "-0.0000 %" in done.stdout
    done = flm("calibrate", "--bags", tmp_path / "hammer", check=False)
    assert done.returncode == 2 and "--bag-pairs" in done.stderr
