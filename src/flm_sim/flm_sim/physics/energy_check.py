"""How well the twin keeps the energy of a free vibration: a blow at the tip of the undamped link,
hub held, with and without the integrator's energy projection (docs/physics.md, "Energy
projection"). Pure numpy on the chain; no rclpy. The demo report's energy table."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_sim.physics.chain import ChainModel, SimResult
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.hammer import HOLD, struck

__all__ = ["EnergyCheck", "energies", "energy_check", "energy_drift"]


@dataclass(frozen=True)
class EnergyCheck:
    """A blow's energy check: the energy's drift with and without the projection."""

    pairs: int
    impulse_n_s: float
    t_end_s: float
    projected: float  # the largest |E - E0| / E0, with the energy projection
    plain: float  # the same without it
    largest_correction: float  # the projection's largest defect in one step, / E
    switches: int  # cable state changes seen at the samples


def energies(model: ChainModel, result: SimResult) -> FloatArray:
    """The total mechanical energy [J] at each sample of ``result``."""
    return np.array([model.energy(q, v) for q, v in zip(result.q, result.v, strict=True)])


def energy_drift(model: ChainModel, result: SimResult, start: int = 0) -> float:
    """The largest departure of the energy from its value at sample ``start``, relative."""
    e = energies(model, result)[start:]
    return float(np.abs(e - e[0]).max() / e[0])


def energy_check(config: TwinConfig, impulse_n_s: float = 0.01, t_end: float = 10.0,
                 rate_hz: float = 100.0) -> EnergyCheck:
    """Strike the tip of ``config``'s link with damping off and follow its energy for
    ``t_end`` [s] at ``rate_hz``, with the energy projection and without it."""
    runs = {}
    for project in (True, False):
        model = ChainModel(config.with_overrides({"damping.ratio": 0.0, "damping.mode": "ratio",
                                                  "solver.energy_projection": project}))
        result = model.simulate(HOLD, t_end, output_rate=rate_hz,
                                initial=struck(model, impulse_n_s))
        runs[project] = (energy_drift(model, result), result)
    (projected, result), (plain, _) = runs[True], runs[False]
    switches = int(np.sum(np.diff((result.tensions > 0).astype(int), axis=0) != 0))
    return EnergyCheck(config.cables.pairs, impulse_n_s, t_end, projected, plain,
                       result.stats["energy_defect"], switches)
