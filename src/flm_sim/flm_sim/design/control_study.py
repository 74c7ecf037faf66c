"""``flm study control``: active vibration control against cable stiffening, on the twin's
chain, case by case (pure; the bags are flm_sim.twin.bag's).

For each preset: the bare link open loop, shaped (flm shape's ZVD at the modes that carry its
residual) and under LQG; one and two cable pairs open loop and under LQG; each LQG designed for
its own configuration by flm control design's defaults. Then the bare nominal link's controller
on plants it was not designed for (stiffness, payload), with noisier lasers, more latency, and a
laser lost for a second. Each row: the peak tip and mid deflection, the time the tip's residual
takes to stay below 0.1 mm, the hub's angle error at the move's end, the peak hub velocity,
acceleration and torque against the H54's, and the energy the hub put in.

Why the peak deflection is what it is: during the move the link bends mostly quasi-statically
under the hub's acceleration (each mode by -gamma a / w^2): the ``quasi_static_mm`` column is
that bound at the move's peak acceleration. A controller that keeps the move's duration cannot
take it away (it would have to slow the move); cables can, by stiffening the link.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flm_common.input_shaper import ShaperSpec
from flm_common.trajectory import Move345
from flm_sim.control.lqg_step import LqgGains
from flm_sim.design.closed_loop import (
    H54_ACCEL_LIMIT,
    H54_TORQUE_LIMIT_NM,
    H54_VELOCITY_LIMIT,
    ClosedLoopRun,
    Disturbance,
    run_move,
)
from flm_sim.design.vibration_control import (
    ControlDesign,
    closed_loop_poles_of,
    design_lqg,
    modal_plant,
)
from flm_sim.physics.config import TwinConfig, preset

__all__ = ["AFTER_S", "RobustCase", "StudyCase", "StudyRow", "quasi_static_mm", "robustness_cases",
           "row_dict", "run_study", "shaped_duration", "study_cases"]

#: how long each run goes on after the move [s]
AFTER_S = 2.0


@dataclass(frozen=True)
class StudyCase:
    """One run of the study: a configuration and how the move is made."""

    preset: str
    pairs: int
    method: str  # open loop | shaped | LQG

    @property
    def label(self) -> str:
        """The row's name."""
        cables = "bare link" if self.pairs == 0 else f"{self.pairs} pair{'s' * (self.pairs > 1)}"
        return f"{self.preset}, {cables}, {self.method}"


@dataclass(frozen=True)
class RobustCase:
    """The bare nominal link's controller on a changed plant or with a disturbance."""

    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    disturbance: Disturbance = field(default_factory=Disturbance)


@dataclass
class StudyRow:
    """A run's figures, and the run."""

    label: str
    figures: dict[str, float]
    run: ClosedLoopRun
    max_pole: float = math.nan  # the closed loop's largest |z| (LQG rows)
    note: str = ""


def study_cases(presets: Iterable[str] = ("nominal", "paper")) -> list[StudyCase]:
    """The study's runs, in the table's order."""
    cases = []
    for name in presets:
        cases += [StudyCase(name, 0, "open loop"), StudyCase(name, 0, "shaped"),
                  StudyCase(name, 0, "LQG")]
        for pairs in (1, 2):
            cases += [StudyCase(name, pairs, "open loop"), StudyCase(name, pairs, "LQG")]
    return cases


def robustness_cases(config: TwinConfig) -> list[RobustCase]:
    """The robustness grid of the issue: stiffness +-20 %, payload 0 and 2x, laser noise x3,
    1 and 3 ms more latency, the tip laser lost for 1 s from mid-move."""
    e, mass = config.link.youngs_modulus, config.payload.mass
    return [RobustCase("as designed"),
            RobustCase("stiffness +20 %", {"link.youngs_modulus": 1.2 * e}),
            RobustCase("stiffness -20 %", {"link.youngs_modulus": 0.8 * e}),
            RobustCase("payload 0", {"payload.mass": 0.0}),
            RobustCase("payload 2x", {"payload.mass": 2.0 * mass}),
            RobustCase("laser noise x3", disturbance=Disturbance(noise_factor=3.0)),
            RobustCase("latency +1 ms", disturbance=Disturbance(extra_latency_s=1e-3)),
            RobustCase("latency +3 ms", disturbance=Disturbance(extra_latency_s=3e-3)),
            RobustCase("tip laser lost 0.5-1.5 s",
                       disturbance=Disturbance(lost_laser="tip", lost_from_s=0.5,
                                               lost_for_s=1.0))]


def quasi_static_mm(config: TwinConfig, move: Move345) -> float:
    """The tip's quasi-static deflection at the move's peak acceleration [mm]: sum over the
    modes of c_tip,i gamma_i / w_i^2 times the acceleration (the bending a move of this
    acceleration needs, whatever controls it)."""
    plant = modal_plant(config, 6)
    gain = float(plant.c[0, 2:2 + plant.modes] @ (plant.gamma / plant.omega**2))
    return 1e3 * abs(gain) * move.peak_accel


def _shaper(config: TwinConfig, move: Move345) -> ShaperSpec:
    from flm_sim.design.residual_modes import shaper_modes

    modes = shaper_modes(config, move)
    (hz, zeta), *more = modes
    return ShaperSpec("zvd", hz, zeta, tuple(more))


def run_study(move: Move345, presets: Iterable[str] = ("nominal", "paper"),
              robust: bool = True,
              runner: Callable[..., ClosedLoopRun] | None = None,
              progress: Callable[[str], None] = lambda text: None) -> dict[str, Any]:
    """The study's rows (``rows``), its robustness rows (``robust``, on the nominal preset's
    bare link) and the limits they are held to. ``runner``: run_move or a function with its
    signature and a ``label`` keyword (a bag writer)."""
    def plain(*args: Any, label: str = "", preset_name: str = "", **kwargs: Any
              ) -> ClosedLoopRun:
        return run_move(*args, **kwargs)

    run = runner or plain
    rows: list[StudyRow] = []
    designs: dict[tuple[str, int], ControlDesign] = {}
    for case in study_cases(presets):
        progress(case.label)
        config = preset(case.preset, {"cables.pairs": case.pairs})
        gains: LqgGains | None = None
        shaper = None
        note = ""
        if case.method == "LQG":
            design = designs[(case.preset, case.pairs)] = design_lqg(config)
            gains = design.gains
        elif case.method == "shaped":
            shaper = _shaper(config, move)
            modes = ", ".join(f"{h:.2f}" for h in (shaper.hz, *(m[0] for m in shaper.more)))
            added = 1e3 * (shaped_duration(move, shaper) - move.duration)
            note = f"ZVD at {modes} Hz, the move {added:.0f} ms longer"
        result = run(config, gains, move, after_s=AFTER_S, shaper=shaper, label=case.label,
                     preset_name=case.preset)
        figures = result.figures()
        figures["quasi_static_mm"] = quasi_static_mm(config, move)
        pole = float(np.abs(designs[(case.preset, case.pairs)].closed_loop_poles).max()) \
            if gains is not None else math.nan
        rows.append(StudyRow(case.label, figures, result, pole, note))
    robust_rows: list[StudyRow] = []
    if robust:
        base_config = preset("nominal", {"cables.pairs": 0})
        nominal = designs.get(("nominal", 0)) or design_lqg(base_config)
        for rc in robustness_cases(base_config):
            progress(f"robustness: {rc.name}")
            config = preset("nominal", {"cables.pairs": 0, **rc.overrides})
            result = run(config, nominal.gains, move, after_s=AFTER_S,
                         disturbance=rc.disturbance, label=f"robustness, {rc.name}",
                         preset_name="nominal")
            pole = math.nan
            if rc.overrides:
                # the nominal controller on the changed plant (the plant's own sampled model)
                plant = design_lqg(config).gains
                pole = float(np.abs(closed_loop_poles_of(nominal.gains, plant)).max())
            elif rc.disturbance == Disturbance():
                pole = float(np.abs(nominal.closed_loop_poles).max())
            note = f"fell back: {result.fallback}" if result.fallback else ""
            robust_rows.append(StudyRow(rc.name, result.figures(), result, pole, note))
    return {"move": {"target_deg": math.degrees(move.target), "duration_s": move.duration},
            "rows": rows, "robust": robust_rows,
            "limits": {"velocity": H54_VELOCITY_LIMIT, "acceleration": H54_ACCEL_LIMIT,
                       "torque_nm": H54_TORQUE_LIMIT_NM}}


def shaped_duration(move: Move345, shaper: ShaperSpec) -> float:
    """The shaped move's duration [s]."""
    from flm_common.input_shaper import shaped

    return float(shaped(move, shaper).duration)


def row_dict(row: StudyRow) -> dict[str, Any]:
    """A row as JSON."""
    return {"label": row.label, **row.figures, "max_pole": row.max_pole, "note": row.note,
            "fallback": row.run.fallback}

