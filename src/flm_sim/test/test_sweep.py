"""flm sweep's core without Dask: the designs, one configuration's answers (held against the
twin's own commands), the table on disk (read back with pyarrow, which wrote it) and resume,
the report. The Dask engine across processes: tests/test_sweep_dask.py."""

import json
import math
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest

from flm_common.resources import find_executable
from flm_common.trajectory import Move345
from flm_sim.physics.buckling import compression_along_move
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import preset
from flm_sim.physics.modes import natural_modes
from flm_sim.sweep.cases import (
    LABEL_OUTPUTS,
    MID_LASER_X_M,
    OUTPUTS,
    SWEEP_TOLERANCE,
    SweepError,
    SweepSettings,
    base_config,
    case_key,
    check_design,
    evaluate,
    grid_design,
    parse_grid,
    parse_range,
    run_batch,
    sample_design,
)
from flm_sim.sweep.engine import MAX_BATCH, make_batches, run_sweep
from flm_sim.sweep.report import pareto_front, write_report
from flm_sim.sweep.store import PARTS, RESULTS, SweepStore, settings_of

#: `flm` where its command runs it: the venv's, or the colcon install's (lib/flm_analysis/)
FLM = find_executable("flm_analysis", "flm")

FAST = {"link.segments": 8}


@pytest.mark.parametrize("item, key, values", [
    ("cables.second_pair_x=0.05:0.45:5", "cables.second_pair_x", [0.05, 0.15, 0.25, 0.35, 0.45]),
    ("payload.mass=0.06,0.12,0.18", "payload.mass", [0.06, 0.12, 0.18]),
    ("cables.pairs=0:2:5", "cables.pairs", [0.0, 1.0, 2.0]),  # integers, each once
    ("move.target_deg=45:45:1", "move.target_deg", [45.0]),
])
def test_grid_items(item, key, values):
    k, v = parse_grid(item)
    assert k == key and v == pytest.approx(values)


@pytest.mark.parametrize("item", ["cables.pretension", "cables.pretension=1:2", "=1,2",
                                  "cables.pretension=1:2:0", "cables.pretension=a,b",
                                  "cables.pretension=nan,1"])
def test_bad_grid_items_say_how_to_write_them(item):
    with pytest.raises(SweepError, match="--grid"):
        parse_grid(item)


@pytest.mark.parametrize("item", ["x=2:1", "x=1", "x=1:inf", "x"])
def test_bad_ranges(item):
    with pytest.raises(SweepError, match="--range"):
        parse_range(item)


def test_a_grid_is_every_combination_the_last_fastest():
    design = grid_design([("a", [1.0, 2.0]), ("b", [3.0, 4.0, 5.0])])
    assert design == [{"a": 1, "b": 3}, {"a": 1, "b": 4}, {"a": 1, "b": 5},
                      {"a": 2, "b": 3}, {"a": 2, "b": 4}, {"a": 2, "b": 5}]
    with pytest.raises(SweepError, match="twice"):
        grid_design([("a", [1.0]), ("a", [2.0])])


def test_a_sample_is_a_seeded_latin_hypercube():
    ranges = [("cables.pretension", 0.0, 10.0), ("payload.mass", 0.05, 0.2)]
    design = sample_design(20, ranges, seed=3)
    assert design == sample_design(20, ranges, seed=3)  # so an interrupted one resumes
    assert design != sample_design(20, ranges, seed=4)
    for key, lo, hi in ranges:
        values = np.array([d[key] for d in design])
        # one value in each of the 20 strata of the range
        strata = np.floor((values - lo) / (hi - lo) * 20).astype(int)
        assert sorted(strata) == list(range(20))


def test_a_design_is_checked_before_it_runs():
    settings = SweepSettings(overrides={"cables.pairs": 2})
    with pytest.raises(SweepError, match=r"unknown twin parameter 'cables.pretensoin'"):
        check_design(settings, [{"cables.pretensoin": 1.0}])
    with pytest.raises(SweepError, match=r"cables.pretension=-1"):
        check_design(settings, [{"cables.pretension": 1.0}, {"cables.pretension": -1.0}])
    with pytest.raises(SweepError, match="beyond the link"):
        check_design(settings, [{"cables.second_pair_x": 0.6}])
    with pytest.raises(SweepError, match=r"add --set cables.pairs=2"):
        check_design(SweepSettings(), [{"cables.second_pair_x": 0.2}])
    with pytest.raises(SweepError, match="preset"):
        SweepSettings(preset="steel")


def test_a_configurations_answers_are_the_twins_own():
    """Each answer against the command that gives it alone: flm modes (frequencies), the
    chain's run (deflections, tension, torque) and flm buckling's check (the margin)."""
    values = {"cables.pretension": 4.0, "payload.mass": 0.12, "move.duration_s": 0.8}
    settings = SweepSettings(overrides=FAST)
    row = evaluate(settings, values)
    config = preset("nominal", {**FAST, "cables.pretension": 4.0, "payload.mass": 0.12})
    assert row["error"] == ""
    assert [row["f1_hz"], row["f2_hz"], row["f3_hz"]] == pytest.approx(
        natural_modes(config, "taut", 3).frequencies_hz, rel=1e-12)
    move = Move345(0.0, math.radians(45.0), 0.8)
    res = ChainModel(config, sensor_x=[0.5, MID_LASER_X_M]).simulate(move, 1.8,
                                                                     output_rate=1000.0)
    during, after = res.t <= 0.8, res.t > 0.8
    assert row["peak_tip_m"] == pytest.approx(np.abs(res.sensor_deflection[during, 0]).max(),
                                              rel=0.02)
    assert row["residual_mid_m"] == pytest.approx(
        np.abs(res.sensor_deflection[after, 1]).max(), rel=0.05)
    assert row["peak_hub_torque_nm"] == pytest.approx(np.abs(res.hub_torque).max(), rel=0.01)
    assert row["peak_tension_n"] == pytest.approx(res.tensions.max(), rel=0.02)
    check = compression_along_move(config, move)
    assert row["buckling_margin"] == pytest.approx(check.margin, rel=0.01)
    assert row["peak_compression_n"] == pytest.approx(check.peak_total_compression_n, rel=0.01)
    assert row["cable_slack"] is False and not (res.tensions <= 0.0).any()  # 4 N holds


@pytest.mark.parametrize("overrides, values", [
    ({"cables.pairs": 1}, {"cables.pretension": 0.0, "payload.mass": 0.2}),  # slack, events
    ({"cables.pairs": 2}, {"cables.pretension": 0.3, "move.duration_s": 0.5}),
    ({"cables.pairs": 1}, {"cables.pretension": 5.0, "payload.mass": 0.05}),
])
def test_the_sweeps_newton_tolerance_costs_no_accuracy_the_step_has(overrides, values):
    """The sweep solves each step to SWEEP_TOLERANCE, not the twin's 1e-11, and without the
    twin's energy projection (SWEEP_SOLVER): each answer is held against a 4x finer step
    (0.25 ms, the twin's solver settings) and must be as close to it as the twin's own 1 ms run
    is (twice its error at most, or 1e-6 of the answer): neither the Newton error nor the
    projection's absence matters against the step's."""
    base = {"link.segments": 20, **overrides}
    twins = {"solver.tolerance": 1e-11, "solver.energy_projection": True}
    sweep = evaluate(SweepSettings(overrides=base), values)
    twin = evaluate(SweepSettings(overrides={**base, **twins}), values)
    fine = evaluate(SweepSettings(overrides={**base, **twins, "solver.dt": 2.5e-4}), values)
    assert base_config(SweepSettings(overrides=base)).solver.energy_projection is False
    assert SWEEP_TOLERANCE > 1e-11 and sweep["error"] == twin["error"] == fine["error"] == ""
    for key in OUTPUTS:
        if key in LABEL_OUTPUTS or not math.isfinite(fine[key]):
            assert sweep[key] == fine[key] or math.isnan(fine[key])
            continue
        bound = max(2.0 * abs(twin[key] - fine[key]), 1e-6 * abs(fine[key]))
        assert abs(sweep[key] - fine[key]) <= bound, key


def test_slack_cables_and_no_cables():
    slack = evaluate(SweepSettings(overrides=FAST), {"cables.pretension": 0.0})
    assert slack["cable_slack"] is True and slack["cable_state"] == "one_cable"
    # f1 in the state's variant: one cable of the pair pulling (flm modes' 18.53 Hz at N = 20)
    assert slack["f1_hz"] == pytest.approx(
        natural_modes(base_config(SweepSettings(overrides=FAST)).with_overrides(
            {"cables.pretension": 0.0}), "one_cable", 1).frequencies_hz[0], rel=1e-9)
    loose = evaluate(SweepSettings(overrides=FAST), {"cables.pretension": 1.0})
    assert loose["cable_state"] == "slack_in_move"
    bare = evaluate(SweepSettings(overrides={**FAST, "cables.pairs": 0}), {"payload.mass": 0.1})
    assert bare["cable_slack"] is False and bare["peak_tension_n"] == 0.0
    assert bare["cable_state"] == "no_cables"
    assert math.isnan(bare["buckling_margin"])  # no cables, nothing pushes the link


def test_a_configuration_the_twin_cannot_run_is_a_row_with_its_reason():
    row = evaluate(SweepSettings(overrides=FAST), {"cables.pretension": 500.0})
    assert "unstable at rest" in row["error"]
    assert all(math.isnan(row[o]) for o in OUTPUTS if o not in LABEL_OUTPUTS)


def test_batches_hold_one_shape_in_design_order():
    settings = SweepSettings(overrides=FAST)
    design = grid_design([("cables.pairs", [1.0, 2.0]), ("cables.pretension", [0.0, 1.0, 2.0])])
    todo = [(case_key(d), d) for d in design]
    batches = make_batches(settings, todo, workers=1, size=2)
    assert [[v["cables.pairs"] for _, v in b] for b in batches] == [[1, 1], [1], [2, 2], [2]]
    assert [k for b in batches for k, _ in b] == [k for k, _ in todo]


@pytest.mark.parametrize("count, workers, sizes", [
    (100, 2, {16, 17}),  # 6 batches: three each, none left over for one worker alone
    (1000, 2, {50}),  # at most MAX_BATCH
    (10, 2, {1, 2}),  # never an empty batch
    (105, 1, {35}),
])
def test_default_batches_are_even_and_about_three_per_worker(count, workers, sizes):
    settings = SweepSettings(overrides=FAST)
    todo = [(str(k), {"cables.pretension": float(k)}) for k in range(count)]
    batches = make_batches(settings, todo, workers=workers)
    assert {len(b) for b in batches} == sizes
    assert len(batches) % workers == 0 or max(len(b) for b in batches) == MAX_BATCH
    assert [k for b in batches for k, _ in b] == [k for k, _ in todo]


def small_design():
    return grid_design([("cables.pretension", [0.0, 2.0, 4.0]), ("payload.mass", [0.06, 0.18])])


def test_the_table_is_parquet_with_the_settings_and_resumes(tmp_path):
    settings = SweepSettings(overrides=FAST, settle_s=0.3)
    design = small_design()
    first = run_sweep(settings, design[:4], tmp_path, serial=True, progress=False)
    assert (first.ran, first.reused) == (4, 0)
    again = run_sweep(settings, design, tmp_path, serial=True, progress=False)
    assert (again.ran, again.reused) == (2, 4)
    table = pq.read_table(tmp_path / RESULTS)
    assert table.num_rows == 6 and not (tmp_path / PARTS).exists()
    assert set(table.column_names) >= {"cables.pretension", "payload.mass", *OUTPUTS, "key"}
    assert [r["key"] for r in table.to_pylist()] == [case_key(d) for d in design]
    assert settings_of(tmp_path / RESULTS)["settle_s"] == 0.3
    # the rows are those of one run of the whole design
    whole = run_sweep(settings, design, tmp_path / "whole", serial=True, progress=False)
    assert table.to_pylist() == whole.rows


def test_a_table_made_with_other_settings_is_not_mixed_in(tmp_path):
    run_sweep(SweepSettings(overrides=FAST, settle_s=0.3), small_design()[:1], tmp_path,
              serial=True, progress=False)
    with pytest.raises(SweepError, match=r"other settings.*give another --out"):
        run_sweep(SweepSettings(overrides=FAST, settle_s=0.5), small_design()[:1], tmp_path,
                  serial=True, progress=False)


def test_a_damaged_part_costs_a_rerun_not_a_wrong_row(tmp_path):
    settings = SweepSettings(overrides=FAST, settle_s=0.3)
    design = small_design()[:2]
    store = SweepStore(tmp_path, settings.fingerprint())
    store.add(run_batch(settings, [(case_key(design[0]), design[0])]))
    part = next((tmp_path / PARTS).glob("*.parquet"))
    part.write_bytes(part.read_bytes()[:100])  # a part cut short
    (tmp_path / PARTS / ".batch-x.parquet.tmp").write_bytes(b"half")  # a write never finished
    outcome = run_sweep(settings, design, tmp_path, serial=True, progress=False)
    assert outcome.ran == 2 and "unreadable" in outcome.warnings[0]
    assert len(outcome.rows) == 2 and all(r["error"] == "" for r in outcome.rows)


def test_pareto_front_keeps_what_nothing_beats():
    rows = [{"peak_compression_n": c, "residual_tip_m": r, "error": ""}
            for c, r in [(1, 5), (2, 3), (3, 4), (4, 1), (5, 1), (2, 6)]]
    front = pareto_front(rows)
    assert [(r["peak_compression_n"], r["residual_tip_m"]) for r in front] == \
        [(1, 5), (2, 3), (4, 1)]


def test_the_report_has_a_figure_per_parameter_heat_maps_and_the_front(tmp_path):
    settings = SweepSettings(overrides=FAST, settle_s=0.3)
    outcome = run_sweep(settings, small_design(), tmp_path, serial=True, progress=False)
    summary = {"configurations": 6, "ran": 6, "reused": 0, "failed": 0,
               "engine": outcome.engine, "grid": True}
    report = write_report(tmp_path, settings, ["cables.pretension", "payload.mass"],
                          outcome.rows, summary).read_text()
    for name in ("vs_cables_pretension.png", "vs_payload_mass.png", "heatmaps.png",
                 "pareto.png"):
        assert f"figures/{name}" in report and (tmp_path / "figures" / name).stat().st_size
    assert "## Pareto front" in report


def flm(*args):
    return subprocess.run([FLM, "sweep", *args], capture_output=True, text=True,
                          timeout=300)


def test_the_command_writes_the_table_and_the_report(tmp_path):
    done = flm("--segments", "6", "--grid", "cables.pretension=0,3", "--settle", "0.3",
               "--serial", "--out", str(tmp_path), "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (summary["configurations"], summary["ran"], summary["failed"]) == (2, 2, 0)
    assert summary["engine"] == "this process" and summary["swept"] == ["cables.pretension"]
    assert pq.read_table(summary["table"]).num_rows == 2
    assert (tmp_path / "report.md").exists() and (tmp_path / "figures" / "pareto.png").exists()


@pytest.mark.parametrize("args, message", [
    (["--grid", "cables.pretension=0,1", "--sample", "3"], "either --grid items or --sample"),
    ([], "either --grid items or --sample"),
    (["--grid", "cables.pretensoin=0,1"], "unknown twin parameter 'cables.pretensoin'"),
    (["--sample", "4", "--range", "payload.mass=0.2:0.1"], "LO < HI"),
    (["--grid", "cables.pretension=0,1", "--serial", "--workers", "2"], "--serial runs here"),
])
def test_bad_commands_are_one_line(tmp_path, args, message):
    done = flm(*args, "--out", str(tmp_path))
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / RESULTS).exists()


def test_without_its_modules_the_sweep_says_what_to_install(monkeypatch):
    from flm_common.cli_support import CliError
    from flm_sim.commands import sweep as sweep_command

    monkeypatch.setattr(sweep_command, "SWEEP_MODULES", ("dask", "flm_no_such_module"))
    with pytest.raises(CliError, match="needs flm_no_such_module: pip install flm_no_such"):
        sweep_command._check_modules()
