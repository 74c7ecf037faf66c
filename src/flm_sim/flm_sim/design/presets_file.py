"""Writing a calibrated preset into config/presets.yaml, with the fit's inputs and results
recorded beside the values so that the preset can be reproduced (and is, by a test)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from flm_sim.design.calibration import PARAMETERS, CalibrationResult, Measurement
from flm_sim.physics.config import preset, presets_path
from flm_sim.physics.modes import natural_modes

__all__ = ["CONVERGED_SEGMENTS", "HEADER", "calibrated_entry", "write_calibrated_preset"]

HEADER = """\
# Physical presets of the twin (flm_sim.physics.config). SI units. A preset lists only what
# differs from the defaults in flm_sim/physics/config.py, which are Table 1 of the paper with
# steel E = Ec = 200 GPa.
# A preset with a `calibration` block was written by `flm calibrate ... --write-preset NAME`:
# its values are that fit's result, not hand-tuned; tests re-run the fit and compare.
"""


#: the segments at which a fitted preset's frequencies are also recorded: converged (the first
#: frequencies of the paper's preset move by under 0.05 % from N = 80 to N = 160)
CONVERGED_SEGMENTS = 160


def calibrated_entry(base: str, data: Sequence[Measurement], result: CalibrationResult,
                     variant: str | None) -> dict[str, Any]:
    """The presets.yaml entry of a calibration's result: the fitted values and the record of
    the fit, which names the chain's N it was fitted at and the frequencies the same values
    give converged (at :data:`CONVERGED_SEGMENTS`), since a fit at N = 20 matches its data
    only at N = 20."""
    fitted = preset(base).with_overrides(result.config_overrides)
    converged = [float(natural_modes(fitted.with_overrides(
        {"cables.pairs": m.pairs, "link.segments": CONVERGED_SEGMENTS}), variant, 1)
        .frequencies_hz[0]) for m in data]
    entry: dict[str, Any] = {"description": (
        f"preset {base!r} with {', '.join(result.fitted)} fitted to the fundamental "
        f"frequencies {[m.frequency_hz for m in data]} Hz for {[m.pairs for m in data]} pairs")}
    for path, value in result.config_overrides.items():
        section, key = path.split(".")
        entry.setdefault(section, {})[key] = value
    entry["calibration"] = {
        "base_preset": base,
        "variant": variant or "state",
        "segments": fitted.link.segments,
        "unknowns": list(result.fitted),
        "measured": [{"pairs": m.pairs, "frequency_hz": m.frequency_hz} for m in data],
        "fitted": {PARAMETERS[k]: v for k, v in result.fitted.items()},
        "uncertainty_percent": result.uncertainty_percent,
        "model_hz": result.model_hz,
        "residuals_percent": result.residuals_percent,
        "converged_segments": CONVERGED_SEGMENTS,
        "converged_hz": converged,
    }
    return entry


def write_calibrated_preset(name: str, base: str, data: Sequence[Measurement],
                            result: CalibrationResult, variant: str | None,
                            path: Path | None = None) -> Path:
    """Write a calibrated preset into presets.yaml; its path."""
    path = path or presets_path()
    with path.open() as f:
        doc = yaml.safe_load(f)
    base_entry = {k: v for k, v in doc["presets"][base].items()
                  if k not in ("calibration", "description")}
    entry = calibrated_entry(base, data, result, variant)
    for section, values in base_entry.items():
        if isinstance(values, dict):
            entry.setdefault(section, {})
            for key, value in values.items():
                entry[section].setdefault(key, value)
    doc["presets"][name] = entry
    path.write_text(HEADER + yaml.safe_dump(doc, sort_keys=False, width=96))
    return path
