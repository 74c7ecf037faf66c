"""Writing a calibrated preset into config/presets.yaml, with the fit's inputs and results
recorded beside the values so that the preset can be reproduced (and is, by a test)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from flm_sim.design.calibration import PARAMETERS, CalibrationResult, Measurement
from flm_sim.physics.config import presets_path

__all__ = ["HEADER", "calibrated_entry", "write_calibrated_preset"]

HEADER = """\
# Physical presets of the twin (flm_sim.physics.config). SI units. A preset lists only what
# differs from the defaults in flm_sim/physics/config.py, which are Table 1 of the paper with
# steel E = Ec = 200 GPa.
# A preset with a `calibration` block was written by `flm calibrate ... --write-preset NAME`:
# its values are that fit's result, not hand-tuned; tests re-run the fit and compare.
"""


def calibrated_entry(base: str, data: Sequence[Measurement], result: CalibrationResult,
                     variant: str) -> dict[str, Any]:
    """The presets.yaml entry of a calibration's result."""
    entry: dict[str, Any] = {"description": (
        f"preset {base!r} with {', '.join(result.fitted)} fitted to the fundamental "
        f"frequencies {[m.frequency_hz for m in data]} Hz for {[m.pairs for m in data]} pairs")}
    for path, value in result.config_overrides.items():
        section, key = path.split(".")
        entry.setdefault(section, {})[key] = value
    entry["calibration"] = {
        "base_preset": base,
        "variant": variant,
        "unknowns": list(result.fitted),
        "measured": [{"pairs": m.pairs, "frequency_hz": m.frequency_hz} for m in data],
        "fitted": {PARAMETERS[k]: v for k, v in result.fitted.items()},
        "uncertainty_percent": result.uncertainty_percent,
        "model_hz": result.model_hz,
        "residuals_percent": result.residuals_percent,
    }
    return entry


def write_calibrated_preset(name: str, base: str, data: Sequence[Measurement],
                            result: CalibrationResult, variant: str,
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
