"""Repeated trials as statistics (flm_analysis.repeats), on rows of known figures: grouping by
set-up and move, mean / sample std / range against numpy's, and whether the twin is inside."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flm_analysis.repeats import METRICS, RESOLUTION, group_runs, groups_text


def row(name: str, peak: float, rotation: float = 45.0, move_s: float = 1.0) -> dict:
    value = {"tip": peak, "mid": peak / 2}
    return {"name": name, "peak_mm": value, "rms_mm": value, "residual_mm": value,
            "settling_s": value, "frequency_hz": 2.0, "damping_ratio": 0.01,
            "tracking_error_deg": math.nan, "rotation_deg": rotation, "move_s": move_s}


def test_repeats_of_one_set_up_and_move_group_and_their_statistics_are_numpys():
    peaks = [20.0, 20.2, 19.9, 20.1, 20.05]
    runs = [row(f"t{k}", p, move_s=1.0 + 0.001 * k) for k, p in enumerate(peaks)]
    runs += [row("back", 20.0, rotation=-45.0), row("other", 5.0)]
    setups = ["A"] * 6 + ["B"]
    twins = [row("twin", 20.07)] * 7
    groups = group_runs(runs, setups, twins)
    assert [g["runs"] for g in groups] == [[f"t{k}" for k in range(5)], ["back"], ["other"]]
    stats = groups[0]["metrics"]["peak tip mm"]
    assert stats["n"] == 5
    assert stats["mean"] == pytest.approx(np.mean(peaks))
    assert stats["std"] == pytest.approx(np.std(peaks, ddof=1))
    assert (stats["min"], stats["max"]) == (19.9, 20.2)
    assert stats["twin"] == pytest.approx(20.07) and stats["inside"] is True
    assert groups[0]["move"]["duration_s"] == pytest.approx(1.002)
    assert math.isnan(groups[1]["metrics"]["peak tip mm"]["std"])  # one run: no spread
    # a metric no run measured has no statistics and no verdict
    assert groups[0]["metrics"]["track deg"]["n"] == 0
    assert groups[0]["metrics"]["track deg"]["inside"] is None


@pytest.mark.parametrize(("twin", "inside"), [(20.2, True), (20.2 + RESOLUTION["peak tip mm"],
                                                             True), (20.3, False), (19.0, False)])
def test_the_twin_is_inside_the_range_widened_by_what_one_run_resolves(twin, inside):
    runs = [row("a", 20.0), row("b", 20.2)]
    groups = group_runs(runs, ["A", "A"], [row("twin", twin)] * 2)
    assert groups[0]["metrics"]["peak tip mm"]["inside"] is inside


def test_without_a_twin_there_is_no_verdict_and_the_text_shows_each_metric():
    groups = group_runs([row("a", 20.0), row("b", 20.2)], ["", ""], [None, None])
    assert all(s["inside"] is None for s in groups[0]["metrics"].values())
    text = groups_text(groups)
    assert "2 repeats of 45.0 deg in 1.000 s; set-up: not stored" in text
    assert all(label in text for label, _, _ in METRICS)
    assert groups_text(group_runs([row("a", 20.0)], [""], [None])) == ""  # no repeats


@pytest.mark.parametrize(("rotation", "move_s", "same"), [
    (45.4, 1.0, True), (45.0, 1.04, True), (44.0, 1.0, False), (45.0, 1.2, False),
    (30.0, 1.0, False), (45.0, 0.8, False)])
def test_a_repeat_is_the_same_move_within_its_jitter_and_another_move_is_not(rotation, move_s,
                                                                           same):
    groups = group_runs([row("a", 20.0), row("b", 20.0, rotation, move_s)], ["A", "A"],
                        [None, None])
    assert (len(groups) == 1) is same
