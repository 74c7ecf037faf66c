"""Models identified from recorded moves: the modes of the residual vibration after a move
(frequency, damping ratio, amplitude at each laser, with uncertainties) and a discrete
state-space model of the hub angle -> the lasers, fitted on one move and judged on others
(`flm identify`; `flm shape --from-bag`). Pure (numpy, scipy; python-control for the
realization).

Why these methods. After the move's last setpoint the hub is held and the link rings freely:
its deflections are a sum of decaying modes, the textbook case for the Eigensystem
Realization Algorithm (ERA; Juang & Pappa 1985), which python-control implements
(``control.eigensys_realization``): the free decay stands for the impulse response of a
system whose input matrix is the state at the move's end. Both lasers go in together (one
realization, one set of poles). The data is first low-passed and decimated (scipy's
zero-phase FIR ``decimate``, DECIMATE x): the modes of interest lie far below 1 kHz, and the
Hankel matrix can then span the whole record, which is what averages the lasers' noise out.
Each pole's amplitude at each laser is a linear least-squares fit of the modes to the
measured decay; the uncertainties are a parametric bootstrap (the fit plus white noise of the
residual's size, identified again DRAWS times). A mode is kept where its amplitude at a laser
is BOOTSTRAP_SIGMAS times its own spread, its damping ratio in (0, MAX_ZETA) and its
frequency below NYQUIST_FRACTION of the decimated rate. N4SID (``nfoursid``) was the other
candidate: it identifies from the whole input-output record at once, but it would bring pandas
into the suite, and for a lightly damped link whose input (the hub's move) is over in a second
the free decay is where the modes are best seen.

The state-space model is the modes' own: each mode rings at the lasers as
g_l,i s^2 / (s^2 + 2 zeta_i w_i s + w_i^2) of the hub angle (the link in the hub frame sees
the hub's acceleration; the s^2 makes angle the input), with the gains g the linear
least-squares fit to a recorded move (its hub angle in, its lasers out), sampled with a zero-
order hold at the lasers' rate (python-control's ``sample_system``). Its fit on moves it was
not fitted to: VAF (1 - var(error) / var(measured)) and NRMSE (1 - |error| / |measured -
mean|, MATLAB's ``compare``), per laser.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flm_common.arrays import FloatArray
from flm_common.bag.moves import Run

__all__ = ["BOOTSTRAP_SIGMAS", "DECIMATE", "DRAWS", "LASERS", "MATCH_FRACTION", "MAX_MISSING",
           "MAX_ZETA", "NYQUIST_FRACTION", "ORDER", "SETTLE_S", "FitScore", "IdentificationError",
           "IdentifiedMode", "IdentifiedModel", "Record", "decay_of", "free_decay_modes",
           "modal_model", "record_of", "score"]

LASERS = ("tip", "mid")


class IdentificationError(ValueError):
    """What identification cannot do, and why (a ValueError: the commands' one error line)."""
#: the decimation of the 1 kHz record before the realization
DECIMATE = 4
#: the realization's order (twice the modes it can hold)
ORDER = 12
#: the Hankel matrix's block rows and columns at most (2.4 s of the decimated record each)
MAX_ROWS = 600
#: parametric bootstrap draws for the uncertainties
DRAWS = 10
#: the residual-flexibility mode of the model: this many times the highest identified mode's
#: frequency (at least RESIDUAL_MIN_HZ), this damping ratio
RESIDUAL_FACTOR = 2.0
RESIDUAL_MIN_HZ = 50.0
RESIDUAL_ZETA = 0.7
#: a draw's pole within this fraction of |s| of an identified one is that mode again
MATCH_FRACTION = 0.02
#: a mode is kept where its amplitude is this many times its bootstrap spread at a laser
BOOTSTRAP_SIGMAS = 5.0
#: the largest damping ratio a mode of the link may have
MAX_ZETA = 0.3
#: modes above this fraction of the decimated Nyquist rate are the filter's, not the link's
NYQUIST_FRACTION = 0.8


@dataclass(frozen=True)
class IdentifiedMode:
    """A mode of the free decay: frequency [Hz], damping ratio, amplitude at each laser [m]
    at the decay's start, each with its bootstrap standard deviation."""

    hz: float
    zeta: float
    amplitude_m: dict[str, float]
    hz_std: float = math.nan
    zeta_std: float = math.nan
    amplitude_std_m: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The mode as plain data."""
        return {"hz": self.hz, "hz_std": self.hz_std, "zeta": self.zeta,
                "zeta_std": self.zeta_std, "amplitude_m": self.amplitude_m,
                "amplitude_std_m": self.amplitude_std_m}


@dataclass
class Record:
    """One recorded move on the lasers' time grid: time [s] from the move's start, the hub
    angle [rad] (measured), the lasers' deflections (2, n) [m], when the move ended [s]."""

    t: FloatArray
    hub_angle: FloatArray
    deflection: FloatArray
    move_end_s: float
    name: str = ""
    #: each laser's noise (standard deviation before the move) [m], if known
    noise_m: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FitScore:
    """A model against a record it was (or was not) fitted to, per laser."""

    record: str
    fitted_to: bool
    vaf: dict[str, float]
    nrmse: dict[str, float]
    #: the VAF a perfect model would score there, the lasers' noise left: 1 - noise^2 / var
    vaf_ceiling: dict[str, float] = field(default_factory=dict)


@dataclass
class IdentifiedModel:
    """The modes' state-space model, hub angle [rad] -> the lasers' deflections [m]: discrete
    (A, B, C, D) at ``dt``, its continuous form, the modes and gains, and how it fits."""

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    dt: float
    modes: list[IdentifiedMode]
    gains: FloatArray  # (lasers, modes)
    continuous: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
    scores: list[FitScore] = field(default_factory=list)

    def simulate(self, hub_angle: FloatArray) -> FloatArray:
        """The lasers' deflections (2, n) for the hub angle sampled every ``dt``, from rest at
        its first value (the model sees the change of angle)."""
        u = np.asarray(hub_angle, dtype=float) - float(hub_angle[0])
        x = np.zeros(self.a.shape[0])
        out = np.empty((self.c.shape[0], len(u)))
        for k, uk in enumerate(u):
            out[:, k] = self.c @ x + self.d[:, 0] * uk
            x = self.a @ x + self.b[:, 0] * uk
        return out

    def save(self, path: Any) -> list[Any]:
        """``path``.npz and ``path``.mat (scipy.io.savemat): A, B, C, D, dt, the modes and the
        names, as flm linearize writes its model."""
        import scipy.io

        data = {"A": self.a, "B": self.b, "C": self.c, "D": self.d, "dt": self.dt,
                "modes_hz": np.array([m.hz for m in self.modes]),
                "modes_zeta": np.array([m.zeta for m in self.modes]),
                "gains": self.gains, "input_name": "hub angle",
                "output_names": np.array([f"laser_{laser}_range_minus_standoff"
                                          for laser in LASERS]),
                "units": np.array(["input: rad", "outputs: m, m", "time: s"]),
                "source": "identified"}
        path.parent.mkdir(parents=True, exist_ok=True)
        npz, mat = path.with_suffix(".npz"), path.with_suffix(".mat")
        np.savez(npz, **data)  # type: ignore[arg-type]
        scipy.io.savemat(mat, data)
        return [npz, mat]


#: the free decay starts this long after the move's end (the servo settling onto its hold) [s]
SETTLE_S = 0.02
#: a record may miss at most this fraction of a laser's samples (bridged by interpolation)
MAX_MISSING = 0.02


def record_of(run: Run) -> Record:
    """A recorded move (flm_common.bag.moves.Run) on the tip laser's time grid: the mid laser
    and the hub's measured angle (joint_states) interpolated onto it. ValueError where the
    bag lacks joint_states or a laser misses more than MAX_MISSING of its samples."""
    t = np.asarray(run.t["tip"], dtype=float)
    if len(run.hub_t) < 10:
        raise ValueError(f"{run.name}: no joint_states: the hub's angle is the model's input")
    rows = []
    for laser in LASERS:
        tl, yl = np.asarray(run.t[laser]), np.asarray(run.deflection[laser])
        ok = np.isfinite(yl)
        missing = 1.0 - ok.mean()
        if missing > MAX_MISSING:
            raise ValueError(f"{run.name}: laser/{laser} has no value in {100 * missing:.0f} % "
                             "of its samples (out of range, or unplugged): not identified")
        rows.append(np.interp(t, tl[ok], yl[ok]))
    inside = (t >= run.hub_t[0]) & (t <= run.hub_t[-1])
    t = t[inside]
    deflection = np.vstack(rows)[:, inside]
    hub = np.interp(t, run.hub_t, run.hub_angle)
    return Record(t, hub, deflection, float(run.move_s), run.name, dict(run.noise_m))


def decay_of(record: Record) -> tuple[FloatArray, FloatArray]:
    """The free decay of a record: its samples from SETTLE_S after the move's end."""
    after = record.t > record.move_end_s + SETTLE_S
    return record.t[after], record.deflection[:, after]


def _control() -> Any:
    """python-control, or IdentificationError with the way to install it."""
    try:
        import control
    except ImportError as exc:
        raise IdentificationError(
            "identification needs the Python Control Systems Library: pip install control "
            "(the venv has it: make env)") from exc
    return control


def _realize(y: FloatArray, dt: float, order: int) -> NDArray[np.complexfloating[Any, Any]]:
    """ERA's continuous poles (upper half plane) of the free decay y (outputs, n)."""
    control = _control()

    n = y.shape[1]
    rows = max(order, min(n // 2 - 1, MAX_ROWS))
    sysd, _ = control.eigensys_realization(y[:, None, :], order, m=rows, n=rows, dt=dt)
    lam = np.linalg.eigvals(np.asarray(sysd.A)).astype(complex)
    s = np.log(lam) / dt
    return np.asarray(s[s.imag > 0])


def _amplitudes(t: FloatArray, y: FloatArray, poles: NDArray[np.complexfloating[Any, Any]]
                ) -> tuple[NDArray[np.complexfloating[Any, Any]], FloatArray]:
    """Each pole's complex amplitude at each output (outputs, poles), y ~ Re(sum c e^(s t)),
    by linear least squares; and the fit (outputs, n)."""
    basis = np.exp(np.outer(t, poles))
    design = np.hstack([basis.real, -basis.imag])  # Re(c e^st) = Re c Re e^st - Im c Im e^st
    coef, *_ = np.linalg.lstsq(design, y.T, rcond=None)
    k = len(poles)
    c = (coef[:k] + 1j * coef[k:]).T
    return c, (design @ coef).T


def _decay_poles(t: FloatArray, y: FloatArray, order: int, decimate: int
                 ) -> tuple[NDArray[np.complexfloating[Any, Any]], float]:
    """The physical candidates among the realization's poles, and the decimated step."""
    import scipy.signal

    dt = float(np.median(np.diff(t)))
    yd = scipy.signal.decimate(y, decimate, ftype="fir", zero_phase=True, axis=1) \
        if decimate > 1 else y
    step = dt * decimate
    s = _realize(yd, step, order)
    hz = np.abs(s) / (2.0 * math.pi)
    zeta = -s.real / np.abs(s)
    nyquist = 0.5 / step
    keep = (zeta > 0.0) & (zeta < MAX_ZETA) & (hz < NYQUIST_FRACTION * nyquist) & (hz > 0.05)
    return s[keep], step


def free_decay_modes(t: FloatArray, y: FloatArray, order: int = ORDER,
                     decimate: int = DECIMATE, draws: int = DRAWS,
                     seed: int = 0) -> list[IdentifiedMode]:
    """The modes of a free decay: ``t`` [s] uniformly sampled, ``y`` (2, n) the lasers'
    deflections [m] (finite), largest first (by amplitude at either laser)."""
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[0] != len(LASERS) or y.shape[1] != len(t):
        raise ValueError("y must be (2, len(t)): the tip's and the mid laser's deflections")
    if len(t) < 20 * decimate or not np.all(np.isfinite(y)):
        raise ValueError("the free decay needs finite samples, at least "
                         f"{20 * decimate}, after the move")
    tt = np.asarray(t, dtype=float) - float(t[0])
    poles, _ = _decay_poles(tt, y, order, decimate)
    if not len(poles):
        return []
    amp, fit = _amplitudes(tt, y, poles)
    sigma = np.std(y - fit, axis=1)
    # the parametric bootstrap: the fit plus noise of the residual's size, identified again;
    # each draw's pole nearest to each of the first identification's, if near enough
    rng = np.random.default_rng(seed)
    hz_d = np.full((draws, len(poles)), np.nan)
    zeta_d = np.full((draws, len(poles)), np.nan)
    amp_d = np.full((draws, len(LASERS), len(poles)), np.nan)
    for k in range(draws):
        noisy = fit + rng.normal(0.0, 1.0, y.shape) * sigma[:, None]
        found, _ = _decay_poles(tt, noisy, order, decimate)
        if not len(found):
            continue
        # the draw's own amplitudes (of its own poles: two identified poles near one found
        # pole would split its amplitude between them)
        a, _ = _amplitudes(tt, noisy, found)
        index = np.array([int(np.argmin(np.abs(found - p))) for p in poles])
        pick = found[index]
        near = np.abs(pick - poles) < MATCH_FRACTION * np.abs(poles)
        hz_d[k, near] = np.abs(pick[near]) / (2 * math.pi)
        zeta_d[k, near] = -pick[near].real / np.abs(pick[near])
        amp_d[k][:, near] = np.abs(a[:, index[near]])
    modes = []
    for i, p in enumerate(poles):
        hz, zeta = float(abs(p) / (2 * math.pi)), float(-p.real / abs(p))
        a_i = {laser: float(abs(amp[k, i])) for k, laser in enumerate(LASERS)}
        found_in = np.isfinite(hz_d[:, i])
        if draws and found_in.sum() < 0.5 * draws:
            continue  # the noise alone takes it away: not the link's
        a_std = {laser: float(np.nanstd(amp_d[:, k, i])) if draws else math.nan
                 for k, laser in enumerate(LASERS)}
        if draws and not any(a_i[laser] > BOOTSTRAP_SIGMAS * a_std[laser] for laser in LASERS):
            continue  # within its own spread at both lasers
        modes.append(IdentifiedMode(
            hz, zeta, a_i, float(np.nanstd(hz_d[:, i])) if draws else math.nan,
            float(np.nanstd(zeta_d[:, i])) if draws else math.nan, a_std))
    return sorted(modes, key=lambda m: -max(m.amplitude_m.values()))


def _continuous(modes: Sequence[IdentifiedMode], gains: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The modes' continuous (A, B, C, D), each g s^2 / (s^2 + 2 zeta w s + w^2) of the hub
    angle, in the states [q_i, q_i'] of its strictly proper part."""
    m = len(modes)
    a = np.zeros((2 * m, 2 * m))
    b = np.zeros((2 * m, 1))
    c = np.zeros((gains.shape[0], 2 * m))
    d = np.zeros((gains.shape[0], 1))
    for i, mode in enumerate(modes):
        w = 2.0 * math.pi * mode.hz
        z = mode.zeta
        # s^2 / (s^2 + 2 z w s + w^2) = 1 - (2 z w s + w^2) / (s^2 + 2 z w s + w^2): the
        # companion form of the strictly proper part, and D = 1
        j = 2 * i
        a[j, j + 1] = 1.0
        a[j + 1, j] = -w * w
        a[j + 1, j + 1] = -2.0 * z * w
        b[j + 1, 0] = 1.0
        c[:, j] = -gains[:, i] * w * w
        c[:, j + 1] = -gains[:, i] * 2.0 * z * w
        d[:, 0] += gains[:, i]
    return a, b, c, d


def modal_model(modes: Sequence[IdentifiedMode], fit_on: Record,
                others: Sequence[Record] = ()) -> IdentifiedModel:
    """The state-space model of ``modes`` with its gains fitted to ``fit_on`` (least squares of
    each mode's response to its hub angle against its lasers), scored on it and on
    ``others``."""
    if not modes:
        raise ValueError("no modes to build the model of")
    # the modes above the identified ones still bend the link during the move, quasi-
    # statically (their s^2 / w^2): one heavily damped mode above them stands for them all
    above = max(RESIDUAL_FACTOR * max(m.hz for m in modes), RESIDUAL_MIN_HZ)
    modes = [*modes, IdentifiedMode(above, RESIDUAL_ZETA, {}, math.nan, math.nan, {})]
    dt = float(np.median(np.diff(fit_on.t)))
    unit = IdentifiedModel(*_discrete(modes, np.eye(len(modes)), dt), dt, list(modes),
                           np.eye(len(modes)), _continuous(modes, np.eye(len(modes))))
    # each mode's response with a unit gain is the model with one output per mode
    responses = unit.simulate(fit_on.hub_angle)  # (modes, n)
    gains, *_ = np.linalg.lstsq(responses.T, fit_on.deflection.T, rcond=None)
    gains = gains.T  # (lasers, modes)
    a, b, c, d = _discrete(modes, gains, dt)
    model = IdentifiedModel(a, b, c, d, dt, list(modes), gains, _continuous(modes, gains))
    model.scores = [score(model, fit_on, True), *(score(model, r, False) for r in others)]
    return model


def _discrete(modes: Sequence[IdentifiedMode], gains: FloatArray, dt: float
              ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    control = _control()

    a, b, c, d = _continuous(modes, gains)
    sysd = control.sample_system(control.ss(a, b, c, d), dt, method="zoh")
    return (np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C), np.asarray(sysd.D))


def score(model: IdentifiedModel, record: Record, fitted_to: bool) -> FitScore:
    """VAF and NRMSE of the model's lasers against the record's, per laser."""
    y = model.simulate(record.hub_angle)
    vaf, nrmse, ceiling = {}, {}, {}
    for k, laser in enumerate(LASERS):
        measured = record.deflection[k]
        error = measured - y[k]
        vaf[laser] = float(1.0 - np.var(error) / np.var(measured))
        nrmse[laser] = float(1.0 - np.linalg.norm(error)
                             / np.linalg.norm(measured - np.mean(measured)))
        noise = record.noise_m.get(laser, math.nan)
        ceiling[laser] = float(1.0 - noise**2 / np.var(measured))
    return FitScore(record.name, fitted_to, vaf, nrmse, ceiling)
