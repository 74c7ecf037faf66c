"""`flm compare`: runs side by side: a table on the terminal, report.md with figures overlaying
the runs, and JSON. Pure (matplotlib for the figures)."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flm_analysis.run_metrics import Metrics, curve_differences
from flm_common.bag.moves import Run, load_run, resample
from flm_common.cli_support import jsonable

__all__ = ["FIGURE_AFTER_S", "GRID_DT", "differences", "figure", "load_runs", "progress", "table",
           "write_report"]

GRID_DT = 1e-3
FIGURE_AFTER_S = 3.0


def progress(done: int, total: int, what: str) -> None:
    """A one-line progress bar on stderr (a terminal's only)."""
    if not sys.stderr.isatty():
        return
    width = 30
    filled = int(width * done / max(total, 1))
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {what:40.40}")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def load_runs(paths: Sequence[Path]) -> list[Run]:
    """Each bag's runs (one per move), in the order given."""
    runs = []
    for i, path in enumerate(paths):
        progress(i, len(paths), f"reading {path.name}")
        runs.append(load_run(path))
    progress(len(paths), len(paths), "read")
    return runs


def _fmt(x: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The runs of a report (:func:`write_report`'s ``runs``: a name and a move's metrics
    each) as a text table."""
    head = ("run", "peak tip mm", "peak mid mm", "RMS tip mm", "RMS mid mm", "resid tip mm",
            "settle tip s", "f Hz", "zeta", "track deg", "edges-setpoints ms")
    cells = [head]
    for m in rows:
        cells.append((m["name"], _fmt(m["peak_mm"]["tip"]), _fmt(m["peak_mm"]["mid"]),
                      _fmt(m["rms_mm"]["tip"]), _fmt(m["rms_mm"]["mid"]),
                      _fmt(m["residual_mm"]["tip"]), _fmt(m["settling_s"]["tip"]),
                      _fmt(m["frequency_hz"], 2), _fmt(m["damping_ratio"], 4),
                      _fmt(m["tracking_error_deg"], 4),
                      "/".join(_fmt(x, 2) for x in m["trigger_vs_setpoints_ms"])))
    widths = [max(len(r[i]) for r in cells) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def differences(runs: Sequence[Run], results: Sequence[Metrics]) -> list[dict[str, float]]:
    """Each run against the first: peak differences in % of the first run's peak, and the
    curves sample by sample (run_metrics.curve_differences)."""
    base = results[0]
    out = []
    for run, m in zip(runs[1:], results[1:], strict=True):
        out.append({**{f"peak_{laser}_diff_pct": 100 * (m.peak_mm[laser] - base.peak_mm[laser])
                       / base.peak_mm[laser] for laser in ("tip", "mid")},
                    **curve_differences(runs[0], run)})
    return out


def figure(runs: Sequence[Run], out: Path, name: str = "compare") -> list[Path]:
    """The comparison's figures (tip and mid deflection of every run, overlaid) written to ``out``;
    their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # the move and its residual: a long bag's other hours are not what the figure is about
    end = min(max(*(r.t["tip"][-1] for r in runs), 0.1),
              max(r.move_s for r in runs) + FIGURE_AFTER_S)
    grid = np.arange(-0.2, end, GRID_DT)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for run in runs:
        y = resample(run, grid)
        axes[0].plot(grid, 1e3 * y["tip"], label=run.name, lw=0.8)
        axes[1].plot(grid, 1e3 * y["mid"], label=run.name, lw=0.8)
        if len(run.hub_t):
            shown = (run.hub_t >= grid[0]) & (run.hub_t <= grid[-1])
            axes[2].plot(run.hub_t[shown], np.degrees(run.hub_angle[shown]), label=run.name,
                         lw=0.8)
    for ax, label in zip(axes, ("tip deflection [mm]", "mid-link deflection [mm]",
                                "hub angle [deg]"), strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.axvline(0.0, color="k", lw=0.5)
    axes[0].legend(fontsize=7)
    axes[2].set_xlabel("time from the trigger's rising edge [s]")
    fig.tight_layout()
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def write_report(runs: Sequence[Run], results: Sequence[Metrics], out: Path,
                 setups: Sequence[str] | None = None, with_twins: bool = False
                 ) -> dict[str, Any]:
    """report.md, compare.png and compare.json of ``runs``; ``setups``: each recorded run's
    set-up as a line (flm_analysis.repeats groups the repeats by it); ``with_twins``: ``runs``
    alternate a recorded run and the twin's of it."""
    from flm_analysis.repeats import group_runs, groups_text

    out.mkdir(parents=True, exist_ok=True)
    figures = figure(runs, out)
    result = {"runs": [{"name": r.name, "truncated": r.truncated, "damaged": list(r.damaged),
                        "config": r.config,
                        **m.as_dict()} for r, m in zip(runs, results, strict=True)],
              "differences_vs_first": differences(runs, results) if len(results) > 1 else []}
    recorded = result["runs"][::2] if with_twins else result["runs"]
    twins = result["runs"][1::2] if with_twins else [None] * len(recorded)
    groups = group_runs(recorded, list(setups or [""] * len(recorded)), twins)
    result["groups"] = groups
    step = 2 if with_twins else 1
    for k, group in enumerate(groups, 1):
        if len(group["runs"]) > 1:  # the repeats overlaid, with the twin of the first
            members = [runs[step * i] for i in group["indices"]]
            if with_twins:
                members.append(runs[step * group["indices"][0] + 1])
            figures += figure(members, out, f"group_{k}")
    (out / "compare.json").write_text(json.dumps(jsonable(result), indent=1))
    lines = ["# flm compare", "", "Runs aligned on their trigger's rising edge; deflection = "
             "range - range before the edge (mm).", "", "```", table(result["runs"]), "```", ""]
    for d, run in zip(result["differences_vs_first"], runs[1:], strict=True):
        lines.append(f"- {run.name} vs {runs[0].name}: peak tip "
                     f"{_fmt(d['peak_tip_diff_pct'], 1)} %, peak mid "
                     f"{_fmt(d['peak_mid_diff_pct'], 1)} %; sample by sample at most "
                     f"{_fmt(d['tip_max_diff_pct_of_peak'], 1)} % (tip) and "
                     f"{_fmt(d['mid_max_diff_pct_of_peak'], 1)} % (mid) of the peak, hub "
                     f"{_fmt(d['hub_max_diff_deg'], 3)} deg, move duration "
                     f"{_fmt(d['move_duration_diff_ms'], 1)} ms")
    for run in runs:
        if run.truncated:
            lines.append(f"- {run.name}: the bag was cut short (recorder killed); analysed up to "
                         "its end")
    repeats = groups_text(groups)
    if repeats:
        lines += ["", "## Repeats", "", "Runs of one set-up and one move, as statistics over "
                  "the repeats (std: sample standard deviation); inside: the twin's value lies "
                  "within the repeats' range, widened by what one run resolves.", "", "```",
                  repeats.strip("\n"), "```"]
    lines += ["", *[f"![{p.stem}]({p.name})" for p in figures], ""]
    (out / "report.md").write_text("\n".join(lines))
    return result
