"""Input shapers for the hub's 3-4-5 move, one definition for hub_driver and the twin: the move
convolved with a shaper's impulses, so that the residual vibration of one mode (frequency f,
damping ratio zeta), or of several (the one-mode shapers convolved), cancels. Pure.

With K = exp(-zeta pi / sqrt(1 - zeta^2)) and the damped half period T/2 = 1 / (2 f_d),
f_d = f sqrt(1 - zeta^2) (Singer & Seering 1990; Singhose, Seering & Singer 1994):

- ``zv``: amplitudes 1/(1+K), K/(1+K) at 0, T/2 (cancels the mode; sensitive to its frequency);
- ``zvd``: 1, 2K, K^2 over (1+K)^2 at 0, T/2, T (zero slope of the residual in frequency too:
  robust to a frequency known to ~10 %);
- ``ei``: extra-insensitive for a tolerated residual V = 5 %: (1+V)/4, (1-V)/2, (1+V)/4 at 0,
  T/2, T (the undamped design; the link's damping ratio is ~1e-3, whose corrections are
  negligible here).

The amplitudes are positive and sum to 1, so the shaped move reaches the same target, lasts
the 3-4-5 move's duration plus the shaper's (T/2 or T), and its peak rate and acceleration are
at most the plain move's (they are checked on the shaped curve all the same).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from math import comb

import numpy as np
from numpy.typing import ArrayLike

from flm_common.arrays import FloatArray
from flm_common.trajectory import Move345

__all__ = ["EI_VIBRATION", "MAX_MODES", "PEAK_SAMPLES", "SHAPERS", "ShapedMove", "ShaperSpec",
           "move_pieces", "pieces_of", "shaped", "shaped_pieces"]

SHAPERS = ("none", "zv", "zvd", "ei")
#: the residual the EI shaper tolerates at its design frequency
EI_VIBRATION = 0.05
#: the most modes one shaper cancels (each adds its delay: half a period or one)
MAX_MODES = 4
#: samples of the shaped curve on which its peak rate and acceleration are found
PEAK_SAMPLES = 4001



def _mode_impulses(kind: str, hz: float, zeta: float) -> tuple[tuple[float, float], ...]:
    """One mode's impulses (time [s], amplitude), the first at 0."""
    root = math.sqrt(1.0 - zeta**2)
    k = math.exp(-zeta * math.pi / root)
    half = 0.5 / (hz * root)
    if kind == "zv":
        return ((0.0, 1.0 / (1.0 + k)), (half, k / (1.0 + k)))
    if kind == "zvd":
        s = (1.0 + k) ** 2
        return ((0.0, 1.0 / s), (half, 2.0 * k / s), (2.0 * half, k * k / s))
    v = EI_VIBRATION
    return ((0.0, (1.0 + v) / 4.0), (half, (1.0 - v) / 2.0), (2.0 * half, (1.0 + v) / 4.0))


def _check_mode(hz: float, zeta: float) -> None:
    if not (math.isfinite(hz) and hz > 0.0):
        raise ValueError(f"the shaper's frequency must be > 0 Hz, got {hz}")
    if not (math.isfinite(zeta) and 0.0 <= zeta < 1.0):
        raise ValueError(f"the shaper's damping ratio must be in [0, 1), got {zeta}")


@dataclass(frozen=True)
class ShaperSpec:
    """A shaper of ``kind`` for a mode of ``hz`` [Hz] with damping ratio ``zeta``, and for each
    further mode of ``more`` ((Hz, damping ratio) pairs): the one-mode shapers convolved, so
    that every one of the modes is cancelled (Singhose, Seering & Singer 1990, "convolved"
    multi-mode shapers; the delays add)."""

    kind: str
    hz: float
    zeta: float = 0.0
    more: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in SHAPERS:
            raise ValueError(f"move.shaper must be one of {list(SHAPERS)}, got {self.kind!r}")
        object.__setattr__(self, "more", tuple((float(h), float(z)) for h, z in self.more))
        if self.kind != "none":
            for hz, zeta in self.modes:
                _check_mode(hz, zeta)
            if len(self.modes) > MAX_MODES:
                raise ValueError(f"a shaper cancels at most {MAX_MODES} modes, got "
                                 f"{len(self.modes)}")

    @property
    def modes(self) -> tuple[tuple[float, float], ...]:
        """Every mode it cancels: (Hz, damping ratio), the first first."""
        return ((self.hz, self.zeta), *self.more)

    def impulses(self) -> tuple[tuple[float, float], ...]:
        """(time [s], amplitude) of each impulse, the first at 0, in time order (impulses of
        the convolution that fall together are merged)."""
        if self.kind == "none":
            return ((0.0, 1.0),)
        out = [(0.0, 1.0)]
        for hz, zeta in self.modes:
            sums = sorted((t1 + t2, a1 * a2) for t1, a1 in out
                          for t2, a2 in _mode_impulses(self.kind, hz, zeta))
            out = []
            for t, a in sums:
                if out and t - out[-1][0] < 1e-12:  # the same delay reached two ways
                    out[-1] = (out[-1][0], out[-1][1] + a)
                else:
                    out.append((t, a))
        return tuple(out)

    @property
    def delay(self) -> float:
        """What the shaper adds to the move's duration [s]."""
        return self.impulses()[-1][0]

    def describe(self) -> str:
        """The shaper in words (kind, modes, damping)."""
        if self.kind == "none":
            return "unshaped"
        modes = " and ".join(f"{hz:.4g} Hz, zeta {zeta:.3g}" for hz, zeta in self.modes)
        return f"{self.kind} shaper at {modes}"


@dataclass(frozen=True)
class ShapedMove:
    """``base`` (a 3-4-5 move from t = 0) convolved with ``shaper``'s impulses. Quacks like a
    Move345 (start, delta, target, duration, at, sample, peak_rate, peak_accel, pieces)."""

    base: Move345
    shaper: ShaperSpec

    @property
    def start(self) -> float:
        """The start angle [rad]."""
        return self.base.start

    @property
    def delta(self) -> float:
        """The change of angle [rad]."""
        return self.base.delta

    @property
    def target(self) -> float:
        """The target angle [rad]."""
        return self.base.target

    @property
    def duration(self) -> float:
        """From the first setpoint to the last: the 3-4-5 move's plus the shaper's delay."""
        return self.base.duration + self.shaper.delay

    @functools.cached_property
    def impulses(self) -> tuple[tuple[float, float], ...]:
        """The shaper's impulses: (time [s], amplitude)."""
        return self.shaper.impulses()

    def at(self, t: float) -> tuple[float, float, float]:
        """Scalar form of :meth:`sample`, pure Python: the control loop calls it every cycle."""
        angle, rate, accel = self.start, 0.0, 0.0
        for ti, a in self.impulses:
            p, r, c = self.base.at(t - ti)
            angle, rate, accel = angle + a * (p - self.start), rate + a * r, accel + a * c
        return angle, rate, accel

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle, rate and acceleration of the shaped curve at times ``t``."""
        tt = np.asarray(t, dtype=float)
        out = np.zeros((3, *tt.shape))
        for ti, a in self.impulses:
            out += a * np.stack(self.base.sample(tt - ti))
        out[0] += self.start * (1.0 - sum(a for _, a in self.impulses))  # nil: weights sum to 1
        return out[0], out[1], out[2]

    @functools.cached_property
    def _peaks(self) -> tuple[float, float]:
        # validated once per move: the rate and the acceleration limits read the same samples
        _, rate, accel = self.sample(np.linspace(0.0, self.duration, PEAK_SAMPLES))
        return float(np.abs(rate).max()), float(np.abs(accel).max())

    @property
    def peak_rate(self) -> float:
        """The largest rate of the shaped curve [rad/s]."""
        return self._peaks[0]

    @property
    def peak_accel(self) -> float:
        """The largest acceleration of the shaped curve [rad/s^2]."""
        return self._peaks[1]

    def pieces(self) -> list[tuple[float, list[float]]]:
        """The curve as polynomial pieces (start time, coefficients)."""
        return shaped_pieces(self.base, self.impulses)


def move_pieces(move: Move345) -> list[tuple[float, list[float]]]:
    """The 3-4-5 move as polynomial pieces (time from its start [s], coefficients of
    (t - piece start)^0..5): the move, then the hold at its target."""
    d, big_t = move.delta, move.duration
    return [(0.0, [move.start, 0.0, 0.0, 10.0 * d / big_t**3, -15.0 * d / big_t**4,
                   6.0 * d / big_t**5]),
            (big_t, [move.target, 0.0, 0.0, 0.0, 0.0, 0.0])]


def _shift(coef: Sequence[float], s: float) -> list[float]:
    """p(u + s) as coefficients in u, for p given in its own variable."""
    out = [0.0] * len(coef)
    for j, c in enumerate(coef):
        for k in range(j + 1):
            out[k] += c * comb(j, k) * s ** (j - k)
    return out


def shaped_pieces(base: Move345, impulses: Sequence[tuple[float, float]]
                  ) -> list[tuple[float, list[float]]]:
    """The sum of the impulses' scaled, delayed 3-4-5 moves as polynomial pieces, one per
    interval between the moves' starts and ends."""
    unit = move_pieces(Move345(0.0, base.delta, base.duration))[0][1]
    edges = sorted({t for ti, _ in impulses for t in (ti, ti + base.duration)})
    pieces = []
    for t0 in edges:
        coef = [base.start, 0.0, 0.0, 0.0, 0.0, 0.0]
        for ti, a in impulses:
            if t0 >= ti + base.duration - 1e-12:
                coef[0] += a * base.delta  # this one has arrived
            elif t0 >= ti - 1e-12:
                for k, c in enumerate(_shift(unit, t0 - ti)):
                    coef[k] += a * c
        pieces.append((t0, coef))
    return pieces


def pieces_of(move: Move345 | ShapedMove) -> list[tuple[float, list[float]]]:
    """A move's polynomial pieces, shaped or not."""
    return move.pieces() if isinstance(move, ShapedMove) else move_pieces(move)


def shaped(base: Move345, shaper: ShaperSpec | None) -> Move345 | ShapedMove:
    """``base`` convolved with ``shaper`` (``base`` itself for none)."""
    return base if shaper is None or shaper.kind == "none" else ShapedMove(base, shaper)
