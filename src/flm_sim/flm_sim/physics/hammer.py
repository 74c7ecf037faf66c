"""The twin's hammer test (the paper's Fig. 11): a lateral impulse at the tip of the link at
rest, hub held, and the spectrum of the tip laser's signal, whose peaks are the modes the tip
sees. Pure numpy on the chain; no rclpy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.trajectory import Move345
from flm_sim.physics.chain import ChainModel, arc_weights
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.modes import natural_modes

__all__ = ["HOLD", "HammerResult", "hammer_test", "struck"]

#: the hub held where it is (a move of zero angle)
HOLD = Move345(0.0, 0.0, 1.0)


@dataclass
class HammerResult:
    """The hammer test's tip response and its spectrum, with the peaks found."""

    t: FloatArray  # [s]
    tip: FloatArray  # the tip laser's deflection [m]
    frequency_hz: FloatArray
    amplitude: FloatArray  # |FFT| of the Hann-windowed tip signal [m]
    modal_hz: FloatArray  # the chain's first natural frequencies (taut cables)

    def peaks_hz(self, count: int = 3, min_hz: float = 0.2) -> FloatArray:
        """The ``count`` largest local maxima of the spectrum above ``min_hz``, ascending."""
        a, f = self.amplitude, self.frequency_hz
        local = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (f[1:-1] > min_hz)) + 1
        best = local[np.argsort(a[local])[::-1][:count]]
        return np.sort(f[best])


def struck(model: ChainModel, impulse_n_s: float) -> tuple[FloatArray, FloatArray]:
    """The state right after a lateral impulse [N s] at the tip of the link at rest, hub held
    (a hammer blow): the velocity the impulse gives it, v = M^-1 J^T p."""
    q, v = model.rest_state()
    tip_w = arc_weights(model.config.link.length, model.segments, model.seg_len)
    v[1:] = np.linalg.solve(model.mu, tip_w * impulse_n_s)
    return q, v


def hammer_test(config: TwinConfig, impulse_n_s: float = 0.002, t_end: float = 8.0,
                rate_hz: float = 1000.0) -> HammerResult:
    """Strike the tip with ``impulse_n_s`` [N s] and record the tip for ``t_end`` [s] at
    ``rate_hz`` (the DAQ's 1 kHz)."""
    model = ChainModel(config)
    result = model.simulate(HOLD, t_end, output_rate=rate_hz,
                            initial=struck(model, impulse_n_s))
    tip = result.sensor_deflection[:, 0]
    window = np.hanning(tip.size)
    amplitude = np.abs(np.fft.rfft((tip - tip.mean()) * window)) * 2.0 / window.sum()
    frequency = np.fft.rfftfreq(tip.size, 1.0 / rate_hz)
    return HammerResult(result.t, tip, frequency, amplitude,
                        natural_modes(config, "taut", 3).frequencies_hz)
