"""The vibration controller's step, as the node runs it 500 times a second: a Kalman estimate
of the link's modes from the two lasers and the hub's encoder, and the LQR's correction of the
3-4-5 move. Pure numpy (no rclpy, no python-control): the gains come from a parameter file that
``flm control design`` (flm_sim.design.vibration_control) wrote.

The model's state X = [x, u_prev, z]: x = [dphi, dphi', eta_1..m, eta_1'..m'] (the hub's
correction to the move and the link's modal coordinates in the hub frame), u_prev the correction
acceleration of the last period (it still acts during this period's first ``latency``), z the
lasers' readings delayed by their output lag. Each cycle k, with y_k = [tip, mid deflection,
hub angle - the move's angle] and the move's acceleration a_k and jerk j_k:

    X_k|k   = X_k|k-1 + M (y_k - C X_k|k-1)          (the current estimate)
    u_k     = -K (X_k|k - R_a a_k - R_j j_k)          (regulate about the move's own deflection)
    X_k+1|k = A X_k|k + B u_k + B_n a_k

With one laser lost (its reading NaN), the current estimate takes that laser's own observer
gain (``m_without_tip`` / ``m_without_mid``: the Kalman gain of the other laser and the hub
alone, zero in the lost laser's column): the modes stay observable from either laser with the
hub, and the estimate goes on without a jump.

R_a a + R_j j is the quasi-static deflection the move's acceleration forces (the modes'
-gamma a / w^2): what a rigid-link controller would leave. Regulating about it, the LQR damps
the vibration and leaves the deflection the move needs alone (regulating about zero, it fought
the move: corrections of 30 deg). The correction u_k is the hub's acceleration added to the
move's; the node integrates it into the angle and rate it streams.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from flm_common.arrays import FloatArray

__all__ = ["GAIN_KEYS", "ONE_LASER_KEYS", "Correction", "LqgGains", "LqgStep"]

#: the parameter file's gain entries (flat, row-major), in this order
GAIN_KEYS = ("a", "b", "b_nominal", "c", "k", "m", "ref_accel", "ref_jerk")
#: the observer's gains with one laser lost (optional: a file without them stops the control
#: when a laser is lost), the lost laser first: tip, mid
ONE_LASER_KEYS = ("m_without_tip", "m_without_mid")


@dataclass(frozen=True)
class LqgGains:
    """A designed controller: its rate, the model (A, B, B_n, C) and its gains (K, M) and the
    move's reference (R_a, R_j); with one laser lost, the observer's gains without it (or None).
    Shapes: A (n, n); B, B_n, K, R_a, R_j (n,); C (3, n); M and the one-laser gains (n, 3), the
    lost laser's column zero."""

    rate_hz: float
    a: FloatArray
    b: FloatArray
    b_nominal: FloatArray
    c: FloatArray
    k: FloatArray
    m: FloatArray
    ref_accel: FloatArray
    ref_jerk: FloatArray
    m_without_tip: FloatArray | None = None
    m_without_mid: FloatArray | None = None

    def __post_init__(self) -> None:
        n = len(self.b)
        want = {"a": (n, n), "b": (n,), "b_nominal": (n,), "c": (3, n), "k": (n,),
                "m": (n, 3), "ref_accel": (n,), "ref_jerk": (n,)}
        want.update({key: (n, 3) for key in ONE_LASER_KEYS if getattr(self, key) is not None})
        for name, shape in want.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise ValueError(f"gain {name} has shape {value.shape}, want {shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"gain {name} is not finite")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f"the control rate must be > 0 Hz, got {self.rate_hz}")
        if n < 3:
            raise ValueError(f"a controller needs at least 3 states, got {n}")
        for lost, key in enumerate(ONE_LASER_KEYS):
            value = getattr(self, key)
            if value is not None and np.any(value[:, lost] != 0.0):
                raise ValueError(f"gain {key} reads the laser it is for losing (its column "
                                 f"{lost} must be zero)")

    @property
    def one_laser(self) -> bool:
        """Whether the controller can go on with either laser lost."""
        return all(getattr(self, key) is not None for key in ONE_LASER_KEYS)

    @property
    def states(self) -> int:
        """The model's order n."""
        return len(self.b)

    def as_parameters(self) -> dict[str, Any]:
        """The gains as the node's parameters (flat double lists, row-major)."""
        out: dict[str, Any] = {"rate_hz": float(self.rate_hz), "states": self.states}
        for key in (*GAIN_KEYS, *ONE_LASER_KEYS):
            if getattr(self, key) is not None:
                out[key] = [float(v) for v in np.asarray(getattr(self, key)).ravel()]
        return out

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> LqgGains:
        """The gains from the node's parameters (ValueError naming a bad or missing one)."""
        try:
            n = int(values["states"])
            rate = float(values["rate_hz"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"the controller's gains need `states` and `rate_hz`: {exc}") \
                from exc
        shapes = {"a": (n, n), "c": (3, n), "m": (n, 3),
                  **{key: (n, 3) for key in ONE_LASER_KEYS}}
        arrays: dict[str, FloatArray] = {}
        for key in (*GAIN_KEYS, *ONE_LASER_KEYS):
            flat = values.get(key)
            if key in ONE_LASER_KEYS and (flat is None or (isinstance(flat, Sequence)
                                                            and len(flat) == 0)):
                continue  # not given: a lost laser stops the control
            if not isinstance(flat, Sequence) or isinstance(flat, str) or not flat:
                raise ValueError(f"the controller's gain `{key}` is missing (run flm control "
                                 "design and pass its file)")
            shape = shapes.get(key, (n,))
            if len(flat) != math.prod(shape):
                raise ValueError(f"the controller's gain `{key}` has {len(flat)} values, want "
                                 f"{math.prod(shape)} for {n} states")
            arrays[key] = np.asarray(flat, dtype=float).reshape(shape)
        return cls(rate, **arrays)


@dataclass(frozen=True)
class Correction:
    """What to stream for the next period: the correction's acceleration ``accel`` and the angle
    and rate it starts the period from (the move's own added to them by the caller)."""

    accel: float
    angle: float
    rate: float


class LqgStep:
    """The controller's state between cycles and its step; not thread-safe (one owner)."""

    def __init__(self, gains: LqgGains) -> None:
        self.gains = gains
        self.dt = 1.0 / gains.rate_hz
        self.x = np.zeros(gains.states)  # X_k|k-1
        self.angle = 0.0  # the correction streamed, integrated from u
        self.rate = 0.0
        self.u = 0.0  # the last period's correction acceleration

    def reset(self) -> None:
        """At rest before a move: no vibration, no correction."""
        self.x[:] = 0.0
        self.angle = self.rate = self.u = 0.0

    def step(self, tip_m: float, mid_m: float, hub_error_rad: float, accel: float,
             jerk: float, accel_limit: float = math.inf, periods: int = 1) -> Correction:
        """One cycle from the measured deflections [m], the hub angle less the move's [rad],
        the move's acceleration [rad/s^2] and jerk [rad/s^3] now: the correction for the period
        that starts now. ``accel_limit``: the move's and the correction's acceleration together
        stay within it (the correction saturated, and the model told the saturated one: the
        hub refuses a setpoint beyond its limit, and a controller that believed it drove one
        would part from the link). ``periods``: how many control periods since the last step
        (more than one when samples were lost or came too late to step): the periods between
        ran on the last correction, as the hub carries it (flm_common.setpoint_stream), so the
        model and the streamed correction are propagated through them on it; stepping as if
        one period had passed, the correction streamed parted from the hub's by its rate times
        the gap, and the hub refused it as a jump. A laser read NaN is lost: the estimate takes
        the other laser's and the hub's alone (ValueError when the gains have no such observer,
        or when both are lost)."""
        g = self.gains
        m = g.m
        if math.isnan(tip_m) or math.isnan(mid_m):
            lost = 0 if math.isnan(tip_m) else 1
            one = getattr(g, ONE_LASER_KEYS[lost])
            if (math.isnan(tip_m) and math.isnan(mid_m)) or one is None:
                raise ValueError("both lasers lost" if math.isnan(tip_m) and math.isnan(mid_m)
                                 else f"no observer without the {('tip', 'mid')[lost]} laser "
                                      "in these gains (flm control design writes one)")
            m = one
            tip_m, mid_m = (0.0, mid_m) if lost == 0 else (tip_m, 0.0)  # its column is zero
        for _ in range(max(1, periods) - 1):
            self.x = g.a @ self.x + g.b * self.u + g.b_nominal * accel
            self._integrate(self.u)
        y = np.array([tip_m, mid_m, hub_error_rad])
        current = self.x + m @ (y - g.c @ self.x)
        u = float(-g.k @ (current - g.ref_accel * accel - g.ref_jerk * jerk))
        u = min(max(u, -accel_limit - accel), accel_limit - accel)
        self.x = g.a @ current + g.b * u + g.b_nominal * accel
        start = Correction(u, self.angle, self.rate)
        self._integrate(u)
        self.u = u
        return start

    def _integrate(self, u: float) -> None:
        """The streamed correction one period on, at acceleration ``u``."""
        self.angle += self.rate * self.dt + 0.5 * u * self.dt**2
        self.rate += u * self.dt
