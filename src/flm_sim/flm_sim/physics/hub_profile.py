"""The hub's reference as a piecewise quintic polynomial, evaluated inside the compiled kernels
(so a step can be split at any instant) and vectorized here for outputs."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.input_shaper import ShapedMove, pieces_of
from flm_common.trajectory import Move345

__all__ = ["HubProfile"]


@dataclass(frozen=True)
class HubProfile:
    """Piece k holds from ``t0[k]`` to ``t0[k + 1]``; angle = sum_j coef[k, j] (t - t0[k])^j.
    Before ``t0[0]`` the hub holds the first piece's start angle."""

    t0: FloatArray
    coef: FloatArray

    @classmethod
    def hold(cls, angle: float) -> HubProfile:
        """A profile that holds ``angle``."""
        coef = np.zeros((1, 6))
        coef[0, 0] = angle
        return cls(np.zeros(1), coef)

    @classmethod
    def from_moves(cls, moves: Sequence[tuple[float, Move345 | ShapedMove]],
                   initial_angle: float | None = None) -> HubProfile:
        """Moves as (start time [s], move), in time order, each from where the last ended."""
        if not moves:
            return cls.hold(0.0 if initial_angle is None else initial_angle)
        angle = moves[0][1].start if initial_angle is None else initial_angle
        t0s, coefs = [], []
        last_end = -np.inf
        for start, move in moves:
            if start < last_end - 1e-12:
                raise ValueError(f"move at t = {start} s starts before the last one ends")
            if abs(move.start - angle) > 1e-9:
                raise ValueError(f"move at t = {start} s starts at {move.start} rad, but the "
                                 f"hub is at {angle} rad")
            for offset, coef in pieces_of(move):
                t0s.append(start + offset)
                coefs.append(coef)
            angle = move.target
            last_end = start + move.duration
        return cls(np.array(t0s), np.array(coefs))

    def sample(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle, rate and acceleration at times ``t``."""
        tt = np.asarray(t, dtype=float)
        k = np.searchsorted(self.t0, tt, side="right") - 1
        tau = np.where(k < 0, 0.0, tt - self.t0[np.maximum(k, 0)])
        c = self.coef[np.maximum(k, 0)]
        powers = tau[..., None] ** np.arange(6)
        angle = (c * powers).sum(-1)
        rate = (c[..., 1:] * np.arange(1, 6) * powers[..., :5]).sum(-1)
        accel = (c[..., 2:] * np.array([2.0, 6.0, 12.0, 20.0]) * powers[..., :4]).sum(-1)
        return angle, rate, accel
