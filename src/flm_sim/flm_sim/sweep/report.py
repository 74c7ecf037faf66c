"""A sweep's report.md and figures: each output against each swept parameter, heat maps of a
two-parameter grid, and the Pareto front of residual tip vibration against peak compression
(both to be small: a stiffer, tauter link vibrates less but is pushed nearer to buckling)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flm_sim.sweep.cases import LABEL_OUTPUTS, OUTPUTS, SweepSettings

__all__ = ["HEATMAP_OUTPUTS", "pareto_front", "write_report"]

#: the outputs a heat map shows
HEATMAP_OUTPUTS = ("f1_hz", "residual_tip_m", "peak_compression_n", "buckling_margin")
PARETO_X, PARETO_Y = "peak_compression_n", "residual_tip_m"


def pareto_front(rows: Sequence[Mapping[str, Any]], x: str = PARETO_X,
                 y: str = PARETO_Y) -> list[Mapping[str, Any]]:
    """The rows no other row beats in both ``x`` and ``y`` (both minimized), by ``x``."""
    ok = [r for r in rows if not r.get("error") and math.isfinite(r[x]) and math.isfinite(r[y])]
    front: list[Mapping[str, Any]] = []
    best = math.inf
    for row in sorted(ok, key=lambda r: (r[x], r[y])):
        if row[y] < best:
            front.append(row)
            best = row[y]
    return front


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_report(out: Path, settings: SweepSettings, swept: Sequence[str],
                 rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> Path:
    """Write report.md with its figures into ``out``; its path."""
    plt = _plt()
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if not r.get("error")]
    names: list[tuple[str, str]] = []
    numeric = [o for o in OUTPUTS if o not in LABEL_OUTPUTS]
    for key in swept:
        fig, axes = plt.subplots(3, 4, figsize=(14, 8.5))
        x = np.array([r[key] for r in ok])
        slack = np.array([bool(r["cable_slack"]) for r in ok])
        for ax, name in zip(axes.flat, numeric, strict=False):
            y = np.array([r[name] for r in ok])
            ax.scatter(x[~slack], y[~slack], s=10, label="cables taut")
            ax.scatter(x[slack], y[slack], s=10, marker="x", label="a cable went slack")
            ax.set_title(name, fontsize=9)
            ax.set_xlabel(key, fontsize=8)
        axes.flat[0].legend(fontsize=7)
        for ax in list(axes.flat)[len(numeric):]:
            ax.axis("off")
        fig.suptitle(f"each output against {key}")
        fig.tight_layout()
        path = figures / f"vs_{key.replace('.', '_')}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        names.append((f"The outputs against {key}", path.name))
    grid = summary.get("grid")
    if grid and len(swept) == 2:
        names.append(("Heat maps", _heatmaps(plt, figures, swept, ok).name))
    front = pareto_front(ok)
    names.append(("Residual tip vibration against peak compression, the Pareto front",
                  _pareto(plt, figures, ok, front).name))
    lines = [
        "# flm sweep", "",
        f"{summary['configurations']} configurations ({summary['ran']} run now, "
        f"{summary['reused']} from the table, {summary['failed']} failed) on "
        f"{summary['engine']}; preset `{settings.preset}`, overrides "
        f"`{dict(settings.overrides)}`, move {settings.target_deg} deg in "
        f"{settings.duration_s} s (unless swept), {settings.settle_s} s after it.", "",
        "Table: `results.parquet` (pyarrow; one row per configuration, the swept parameters by "
        "dotted name, the outputs in SI units, `error` empty when it ran).", "",
        "| output | min | max |", "|---|---|---|"]
    for name in numeric:
        values = [r[name] for r in ok if math.isfinite(r[name])]
        if values:
            lines.append(f"| {name} | {min(values):.4g} | {max(values):.4g} |")
    lines += ["", f"## Pareto front ({PARETO_Y} against {PARETO_X})", "",
              "| " + " | ".join([*swept, PARETO_X, PARETO_Y]) + " |",
              "|" + "---|" * (len(swept) + 2)]
    for row in front:
        lines.append("| " + " | ".join(f"{row[k]:.4g}" for k in [*swept, PARETO_X, PARETO_Y])
                     + " |")
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines += ["", "## Configurations the twin could not run", ""]
        lines += [f"- `{ {k: r[k] for k in swept} }`: {r['error']}" for r in failed[:20]]
    for title, name in names:
        lines += ["", f"## {title}", "", f"![{title}](figures/{name})"]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _heatmaps(plt: Any, figures: Path, swept: Sequence[str],
              rows: Sequence[Mapping[str, Any]]) -> Path:
    kx, ky = swept
    xs = sorted({r[kx] for r in rows})
    ys = sorted({r[ky] for r in rows})
    fig, axes = plt.subplots(1, len(HEATMAP_OUTPUTS), figsize=(4.2 * len(HEATMAP_OUTPUTS), 3.8))
    for ax, name in zip(axes, HEATMAP_OUTPUTS, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            grid[ys.index(r[ky]), xs.index(r[kx])] = r[name]
        image = ax.pcolormesh(xs, ys, grid, shading="nearest")
        fig.colorbar(image, ax=ax)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(kx, fontsize=8)
        ax.set_ylabel(ky, fontsize=8)
    fig.tight_layout()
    path = figures / "heatmaps.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _pareto(plt: Any, figures: Path, rows: Sequence[Mapping[str, Any]],
            front: Sequence[Mapping[str, Any]]) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.scatter([r[PARETO_X] for r in rows], [1e3 * r[PARETO_Y] for r in rows], s=10,
               color="0.6", label="configurations")
    ax.plot([r[PARETO_X] for r in front], [1e3 * r[PARETO_Y] for r in front], "o-",
            color="C3", label="Pareto front")
    ax.set_xlabel("peak total compression of the link [N]")
    ax.set_ylabel("residual tip vibration [mm]")
    ax.legend()
    fig.tight_layout()
    path = figures / "pareto.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
