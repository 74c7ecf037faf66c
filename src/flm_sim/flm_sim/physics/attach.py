"""Where to attach the second cable pair: the paper's Section 3 procedure.

Simulate the move with one pair at the tip, take the deflection curve (hub frame) whose largest
|deflection| is the largest over the move, and report where along the link it peaks, next to
the clamped-pinned beam's first-mode peak (0.581 l) that the paper compares it with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.trajectory import Move345
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.modes import clamped_pinned_peak, natural_modes

__all__ = ["AttachResult", "second_pair_location"]


@dataclass
class AttachResult:
    """Where the second pair goes: the suggested x, and the deflection peak it is placed at."""

    suggested_x_m: float
    suggested_fraction: float
    peak_deflection_m: float
    at_time_s: float
    clamped_pinned_x_m: float
    #: where the same curve peaks measured from the chord hub-tip (the tip pair's own give
    #: removed), and where the first mode with the tip pair peaks
    chord_peak_x_m: float
    mode_peak_x_m: float
    curve_x_m: FloatArray
    curve_y_m: FloatArray


def _parabolic_peak(x: FloatArray, y: FloatArray, i: int) -> float:
    if i == 0 or i == len(y) - 1:
        return float(x[i])
    a, b, c = y[i - 1], y[i], y[i + 1]
    denom = a - 2.0 * b + c
    shift = 0.5 * (a - c) / denom if denom != 0.0 else 0.0
    return float(x[i] + shift * (x[i + 1] - x[i]))


def second_pair_location(config: TwinConfig, move: Move345) -> AttachResult:
    """The second pair's place for ``config`` under ``move``: the peak of the one-pair link's
    deflection."""
    one_pair = config.with_overrides({"cables.pairs": 1})
    result = ChainModel(one_pair).simulate(move, move.duration, output_rate=1000.0)
    y = result.joints[:, :, 1]
    worst = int(np.argmax(np.abs(y).max(axis=1)))
    curve_x, curve_y = result.joints[worst, :, 0], y[worst]
    i = int(np.argmax(np.abs(curve_y)))
    x_peak = _parabolic_peak(curve_x, np.abs(curve_y), i)
    length = config.link.length
    chord = curve_y - curve_y[-1] * curve_x / curve_x[-1]
    j = int(np.argmax(np.abs(chord)))
    mode = natural_modes(one_pair, "taut", count=1)
    k = int(np.argmax(np.abs(mode.shapes[0])))
    return AttachResult(
        suggested_x_m=x_peak, suggested_fraction=x_peak / length,
        peak_deflection_m=float(curve_y[i]), at_time_s=float(result.t[worst]),
        clamped_pinned_x_m=clamped_pinned_peak() * length,
        chord_peak_x_m=_parabolic_peak(curve_x, np.abs(chord), j),
        mode_peak_x_m=_parabolic_peak(mode.x, np.abs(mode.shapes[0]), k), curve_x_m=curve_x,
        curve_y_m=curve_y)
