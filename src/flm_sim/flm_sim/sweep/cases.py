"""Design sweeps over the twin: the design (a grid or a space-filling sample over parameters by
dotted name) and what one configuration answers. Pure (numpy, scipy); the Dask engine that runs
many is flm_sim.sweep.engine, the table flm_sim.sweep.store.

A configuration is the base twin (a preset and ``--set`` overrides) with the swept values, and
the hub move ``move.target_deg`` in ``move.duration_s`` (the names of the hub nodes' parameters)
simulated to ``settle_s`` after the move. Its answers (:data:`OUTPUTS`): the first three natural
frequencies (in the variant of the configuration's cable state: flm_sim.physics.cable_state),
the peak |deflection| of the tip and mid-link lasers during the move
and after it (the residual vibration, as ``flm compare`` measures it: the first second after
the move's end), the peak cable tension, the peak hub torque, the peak total compression of the
link, the buckling margin (flm_sim.physics.buckling: total critical load over peak total
compression, the worst segment), whether a cable went slack, and the cable state the run's
tensions show (``cable_state``: one_cable, taut, slack_in_move, partly_slack, no_cables).
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from flm_common.assignments import split_assignment
from flm_common.trajectory import Move345
from flm_sim.design.shaping import RESIDUAL_WINDOW_S, residual_peak
from flm_sim.errors import SweepError
from flm_sim.physics.buckling import chain_buckling_load, total_compression_margin
from flm_sim.physics.cable_state import state_from_tensions
from flm_sim.physics.chain import ChainModel, SimulationError
from flm_sim.physics.config import ConfigError, TwinConfig, preset
from flm_sim.physics.modes import natural_modes

__all__ = ["INTEGER_KEYS", "LABEL_OUTPUTS", "MID_LASER_X_M", "MOVE_KEYS", "OUTPUTS",
           "SAMPLE_RATE_HZ", "SECOND_PAIR_X", "SWEEP_TOLERANCE", "SweepError", "SweepSettings",
           "base_config", "case_key", "check_design", "check_key", "configure", "evaluate",
           "grid_design", "move_of", "parse_assignment", "parse_grid", "parse_range",
           "run_batch", "sample_design", "shape_of"]

#: the sweep's own parameters beside the twin's: the hub move (the hub nodes' names)
MOVE_KEYS = ("move.target_deg", "move.duration_s")
#: a name for the second pair's position (cables.attach_x[1])
SECOND_PAIR_X = "cables.second_pair_x"
#: integer parameters: grid and sample values are rounded to them
INTEGER_KEYS = ("cables.pairs", "link.segments")
#: per configuration, with units in the name
OUTPUTS = ("f1_hz", "f2_hz", "f3_hz", "peak_tip_m", "peak_mid_m", "residual_tip_m",
           "residual_mid_m", "peak_tension_n", "peak_hub_torque_nm", "peak_compression_n",
           "buckling_margin", "cable_slack", "cable_state")
#: the outputs that are not numbers: a flag and the cable state's name
LABEL_OUTPUTS = ("cable_slack", "cable_state")
#: the outputs are sampled at this rate [Hz] (every 4th step at the default 1 ms)
SAMPLE_RATE_HZ = 250.0
#: where the mid-link laser is [m] (the rig's, whatever the second pair's position)
MID_LASER_X_M = 0.3
#: the sweep's Newton tolerance (``solver.tolerance``) unless ``--set`` gives one: the twin's
#: 1e-11 keeps the energy of 10 s of free vibration, which no answer here needs; at 1e-9 every
#: answer is as close to a 4x finer step's as at 1e-11 (tested), and a configuration costs a
#: fifth less
SWEEP_TOLERANCE = 1e-9
#: nor does any answer need the energy projection (``solver.energy_projection``), which keeps
#: the energy of a free vibration to round-off at one energy evaluation a step of the settling
#: (a sixth of a configuration's cost: 72 configurations/s in one process against 88); off
#: unless ``--set`` turns it on, and the answers are as close to a finer step's without it
#: (tested)
SWEEP_SOLVER = {"solver.tolerance": SWEEP_TOLERANCE, "solver.energy_projection": False}


@dataclass(frozen=True)
class SweepSettings:
    """Everything a configuration's answers depend on beside its swept values."""

    preset: str = "nominal"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    target_deg: float = 45.0
    duration_s: float = 1.0
    settle_s: float = RESIDUAL_WINDOW_S

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", dict(self.overrides))
        if not (math.isfinite(self.settle_s) and self.settle_s > 0.0):
            raise SweepError(f"the settle time must be > 0 s, got {self.settle_s}")
        base_config(self)  # an unknown preset or override fails here, not on the workers

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain data."""
        return asdict(self)

    def fingerprint(self) -> str:
        """The settings as canonical JSON: a table made with others is not resumed."""
        return json.dumps(self.to_dict(), sort_keys=True, default=str)


def base_config(settings: SweepSettings) -> TwinConfig:
    """The sweep's base configuration."""
    return _base_config(settings.fingerprint())


@functools.lru_cache(maxsize=8)
def _base_config(fingerprint: str) -> TwinConfig:
    # once per settings and process: the preset file is parsed once, not per configuration
    data = json.loads(fingerprint)
    try:
        return preset(data["preset"], {**SWEEP_SOLVER, **data["overrides"]})
    except ConfigError as exc:
        raise SweepError(str(exc)) from exc


def check_key(settings: SweepSettings, key: str, value: float) -> None:
    """A swept name must be a twin parameter, the second pair's x or a move parameter."""
    if key in MOVE_KEYS:
        return
    try:
        configure(base_config(settings), {key: value})
    except (ConfigError, ValueError) as exc:
        raise SweepError(f"{key}={value}: {exc}") from exc


def configure(base: TwinConfig, values: Mapping[str, Any]) -> TwinConfig:
    """``base`` with the swept twin values (move keys left out)."""
    overrides: dict[str, Any] = {}
    for key, value in values.items():
        if key in MOVE_KEYS:
            continue
        if key == SECOND_PAIR_X:
            overrides["cables.attach_x"] = [base.cables.attach_x[0], float(value)]
        elif key in INTEGER_KEYS:
            overrides[key] = round(float(value))
        else:
            overrides[key] = value
    return base.with_overrides(overrides) if overrides else base


def move_of(settings: SweepSettings, values: Mapping[str, Any]) -> Move345:
    """The move of one case."""
    target = float(values.get("move.target_deg", settings.target_deg))
    duration = float(values.get("move.duration_s", settings.duration_s))
    return Move345(0.0, math.radians(target), duration)


def case_key(values: Mapping[str, Any]) -> str:
    """A configuration's identity in the table: its values as canonical JSON, hashed."""
    text = json.dumps({k: float(v) for k, v in sorted(values.items())}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


# -- designs -------------------------------------------------------------------------------

def parse_assignment(item: str, option: str) -> tuple[str, str]:
    """KEY and VALUE of an option's KEY=VALUE (SweepError names the option)."""
    pair = split_assignment(item)
    if pair is None or not pair[1]:
        raise SweepError(f"{option} takes KEY=..., got {item!r}")
    return pair


def parse_grid(item: str) -> tuple[str, list[float]]:
    """``KEY=LO:HI:COUNT`` (COUNT values, ends included) or ``KEY=V1,V2,...``."""
    key, spec = parse_assignment(item, "--grid")
    try:
        if ":" in spec:
            lo, hi, count = spec.split(":")
            n = int(count)
            if n < 1:
                raise ValueError
            values = np.linspace(float(lo), float(hi), n).tolist()
        else:
            values = [float(v) for v in spec.split(",")]
    except ValueError:
        raise SweepError(f"--grid {item!r}: give KEY=LO:HI:COUNT (COUNT >= 1) or "
                         "KEY=V1,V2,...") from None
    if not all(math.isfinite(v) for v in values):
        raise SweepError(f"--grid {item!r}: values must be finite")
    if key in INTEGER_KEYS:
        values = sorted({float(round(v)) for v in values})
    return key, values


def parse_range(item: str) -> tuple[str, float, float]:
    """KEY, LO, HI of a --range KEY=LO:HI."""
    key, spec = parse_assignment(item, "--range")
    try:
        lo, hi = (float(v) for v in spec.split(":"))
    except ValueError:
        raise SweepError(f"--range {item!r}: give KEY=LO:HI") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SweepError(f"--range {item!r}: LO < HI, both finite")
    return key, lo, hi


def grid_design(grids: Sequence[tuple[str, Sequence[float]]]) -> list[dict[str, float]]:
    """Every combination, the last parameter varying fastest."""
    keys = [k for k, _ in grids]
    if len(set(keys)) != len(keys):
        raise SweepError(f"a parameter is swept twice: {keys}")
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(v for _, v in grids))]


def sample_design(count: int, ranges: Sequence[tuple[str, float, float]],
                  seed: int = 0) -> list[dict[str, float]]:
    """A Latin hypercube of ``count`` configurations over the ranges (scipy.stats.qmc, seeded:
    the same command gives the same design, so an interrupted sample resumes)."""
    from scipy.stats import qmc

    if count < 1:
        raise SweepError(f"--sample takes a count >= 1, got {count}")
    keys = [k for k, _, _ in ranges]
    if not keys or len(set(keys)) != len(keys):
        raise SweepError(f"--sample needs each --range KEY=LO:HI once, got {keys}")
    unit = qmc.LatinHypercube(d=len(keys), seed=seed).random(count)
    lo = np.array([r[1] for r in ranges])
    hi = np.array([r[2] for r in ranges])
    points = qmc.scale(unit, lo, hi)
    design = []
    for row in points:
        values = {}
        for key, v in zip(keys, row, strict=True):
            values[key] = float(round(v)) if key in INTEGER_KEYS else float(v)
        design.append(values)
    return design


def check_design(settings: SweepSettings, design: Sequence[Mapping[str, float]]) -> None:
    """Every swept name and each value's extremes are checked here, before any worker runs."""
    if not design:
        raise SweepError("the design is empty")
    keys = list(design[0])
    for key in keys:
        values = [d[key] for d in design]
        for value in (min(values), max(values)):
            check_key(settings, key, value)
    if SECOND_PAIR_X in keys:
        pairs = [configure(base_config(settings), d).cables.pairs for d in design]
        if max(pairs) < 2:
            raise SweepError(f"{SECOND_PAIR_X} is swept but no configuration has two pairs: "
                             "add --set cables.pairs=2")


# -- one configuration ---------------------------------------------------------------------

def evaluate(settings: SweepSettings, values: Mapping[str, float]) -> dict[str, Any]:
    """The answers for one configuration; a configuration the twin cannot run (unstable at
    rest, an integration that fails) gets NaN answers and its reason in ``error``."""
    row: dict[str, Any] = dict.fromkeys(OUTPUTS, math.nan)
    row["cable_slack"] = False
    row["cable_state"] = ""
    row["error"] = ""
    try:
        config = configure(base_config(settings), values)
        move = move_of(settings, values)
        row.update(_answers(config, move, settings.settle_s))
    except (ValueError, SimulationError, np.linalg.LinAlgError) as exc:
        row["error"] = str(exc) or type(exc).__name__
    return row


def _answers(config: TwinConfig, move: Move345, settle_s: float) -> dict[str, Any]:
    freqs = natural_modes(config, count=3).frequencies_hz  # the state's variant
    model = ChainModel(config, sensor_x=[config.link.length, MID_LASER_X_M])
    res = model.simulate(move, move.duration + settle_s, output_rate=SAMPLE_RATE_HZ)
    state = state_from_tensions(config.cables.pretension, res.t, res.tensions, move.duration)
    during = res.t <= move.duration
    deflection = np.abs(res.sensor_deflection)
    compression = -res.axial_force
    answers: dict[str, Any] = {
        "f1_hz": float(freqs[0]), "f2_hz": float(freqs[1]), "f3_hz": float(freqs[2]),
        "peak_tip_m": float(deflection[during, 0].max()),
        "peak_mid_m": float(deflection[during, 1].max()),
        "residual_tip_m": residual_peak(res.t, deflection[:, 0], move.duration),
        "residual_mid_m": residual_peak(res.t, deflection[:, 1], move.duration),
        "peak_tension_n": float(res.tensions.max()) if res.tensions.size else 0.0,
        "peak_hub_torque_nm": float(np.abs(res.hub_torque).max()),
        "peak_compression_n": float(max(0.0, compression.max())),
        "cable_slack": bool(res.tensions.size and (res.tensions <= 0.0).any()),
        "cable_state": state.state,
    }
    if config.cables.pairs:
        # the run's own model: its incremental critical load, as flm buckling's (no pinned case,
        # no one-pair comparison: the margin needs only this)
        critical = chain_buckling_load(model, "cables")
        answers["buckling_margin"] = total_compression_margin(compression, critical).margin
    return answers


def run_batch(settings: SweepSettings, batch: Sequence[tuple[str, Mapping[str, float]]]
              ) -> list[dict[str, Any]]:
    """A worker's task: each (key, values) evaluated, as table rows (values, answers, key)."""
    rows = []
    for key, values in batch:
        row: dict[str, Any] = {k: float(v) for k, v in values.items()}
        row.update(evaluate(settings, values))
        row["key"] = key
        rows.append(row)
    return rows


def shape_of(settings: SweepSettings, values: Mapping[str, float]) -> tuple[int, int]:
    """(segments, pairs): configurations of one shape share the compiled kernels' array sizes,
    so a batch holds one shape."""
    base = base_config(settings)
    segments = round(values.get("link.segments", base.link.segments))
    pairs = round(values.get("cables.pairs", base.cables.pairs))
    return segments, pairs
