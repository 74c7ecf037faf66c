"""Which modes carry the residual vibration a laser sees after a move, and so which modes a
shaper must cancel there (flm shape, the twin's own shaper design). Pure.

The twin's chain runs the plain move; its state at the move's end (segment angles and rates in
the hub frame) is projected on the linearized link's modes in the cable state's variant
(flm_sim.physics.cable_state): mode i then rings at the laser with amplitude
|c . phi_i| sqrt(eta_i^2 + ((eta_i' + zeta_i w_i eta_i) / w_di)^2), c the laser's weights.
The design takes the fewest modes, largest first, that leave at most LEFT_FRACTION of the sum
of the amplitudes (an upper bound of the residual's peak), at most MAX_DESIGN_MODES: the tip
of the paper preset's one-pair link, near the first mode's node, is carried by the second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_sim.design.linear_model import LASER_X_M
from flm_sim.physics.cable_state import DEFAULT_MOVE, HubMove, variant_for
from flm_sim.physics.chain import ChainModel, arc_weights
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import generalized_eigh, linearize
from flm_sim.physics.modes import modal_damping

__all__ = ["LEFT_FRACTION", "MAX_DESIGN_MODES", "MODES_CONSIDERED", "OUTPUTS", "ResidualMode",
           "design_modes", "modal_amplitudes", "residual_modes", "shaper_modes"]

#: the lasers a design can be for, and where they are [m]
OUTPUTS = {"tip": LASER_X_M[0], "mid": LASER_X_M[1]}
#: the share of the residual (sum of the modes' amplitudes) a design may leave uncancelled
LEFT_FRACTION = 0.05
#: the most modes a design cancels (each adds its delay to the move)
MAX_DESIGN_MODES = 3
#: the modes the residual is projected on
MODES_CONSIDERED = 8


@dataclass(frozen=True)
class ResidualMode:
    """One mode of the residual at a laser: frequency [Hz], damping ratio, amplitude [m] and
    its share of the sum of the modes' amplitudes."""

    hz: float
    zeta: float
    amplitude_m: float
    share: float


def modal_amplitudes(config: TwinConfig, beta: FloatArray, rate: FloatArray, x_m: float,
                     count: int = MODES_CONSIDERED) -> list[ResidualMode]:
    """The free vibration from segment angles ``beta`` and their rates (hub frame, the hub
    still) as modes at the point ``x_m`` of the link, largest amplitude first."""
    model = ChainModel(config)
    m, k = linearize(model, variant_for(config))
    w2, phi = generalized_eigh(k, m)
    count = min(count, len(w2))
    w2, phi = w2[:count], phi[:, :count]
    omega = np.sqrt(w2)
    zeta = modal_damping(model.cj, phi, omega)
    eta, deta = phi.T @ m @ beta, phi.T @ m @ rate
    damped = omega * np.sqrt(1.0 - np.minimum(zeta, 0.99) ** 2)
    at_x = np.abs(arc_weights(x_m, model.segments, model.seg_len) @ phi)
    amplitude = at_x * np.sqrt(eta**2 + ((deta + zeta * omega * eta) / damped) ** 2)
    total = float(amplitude.sum())
    order = np.argsort(-amplitude)
    return [ResidualMode(float(omega[i] / (2.0 * math.pi)), float(zeta[i]),
                         float(amplitude[i]), float(amplitude[i] / total) if total else 0.0)
            for i in order]


def residual_modes(config: TwinConfig, move: HubMove = DEFAULT_MOVE,
                   output: str = "tip") -> list[ResidualMode]:
    """The modes of the twin's residual at ``output`` (tip or mid) after ``move``: the chain's
    own state at the move's end, projected on the modes."""
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {list(OUTPUTS)}, got {output!r}")
    model = ChainModel(config)
    period = 1e-3
    res = model.simulate(move, math.ceil(move.duration / period) * period + period,
                         output_rate=1.0 / period)
    end = int(np.searchsorted(res.t, move.duration - 1e-9))
    # the hub is still from the move's end: the hub frame's angles and rates are the free
    # vibration's initial state
    return modal_amplitudes(config, res.q[end, 1:], res.v[end, 1:], OUTPUTS[output])


def shaper_modes(config: TwinConfig, move: HubMove = DEFAULT_MOVE,
                 output: str = "tip") -> list[tuple[float, float]]:
    """The design for ``move``'s residual at ``output``: (Hz, damping ratio) of each mode a
    shaper must cancel, the largest first (what the twin shapes with move.shaper_hz 0)."""
    return [(m.hz, m.zeta) for m in design_modes(residual_modes(config, move, output))]


def design_modes(modes: list[ResidualMode], left: float = LEFT_FRACTION,
                 most: int = MAX_DESIGN_MODES) -> list[ResidualMode]:
    """The fewest of ``modes`` (largest first) whose others carry at most ``left`` of the
    residual, at most ``most``."""
    chosen: list[ResidualMode] = []
    rest = 1.0
    for mode in sorted(modes, key=lambda m: -m.share):
        if rest <= left or len(chosen) >= most:
            break
        chosen.append(mode)
        rest -= mode.share
    return chosen
