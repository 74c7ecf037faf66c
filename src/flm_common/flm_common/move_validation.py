"""Validation of hub move commands, one module for hub_driver and the twin alike.

Both nodes reject the same commands with the same messages, so a script that works against the
twin behaves identically against the rig. Everything here is pure: no rclpy, no hardware.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from flm_common.contract import JOINT_NAME
from flm_common.errors import MoveRejected
from flm_common.input_shaper import ShapedMove, ShaperSpec, shaped
from flm_common.trajectory import Move345

__all__ = ["MAX_DURATION_S", "MIN_DURATION_S", "NOT_MOVING", "STOPPED", "CommandGate", "HubMove",
           "MoveLimits", "MoveRejected", "TrajectoryPoint", "command_result", "require_enabled",
           "shaper_from_parameters", "validate_move", "validate_trajectory"]

#: what a validated move is: the plain 3-4-5 curve or a shaped one
HubMove = Move345 | ShapedMove

#: the shortest and the longest move accepted [s]
MIN_DURATION_S = 1e-3
MAX_DURATION_S = 3600.0
#: hub/stop's answers, the same from both nodes
STOPPED = "stopped; holding"
NOT_MOVING = "not moving"


@dataclass(frozen=True)
class MoveLimits:
    """Hub limits in SI units: angles [rad], rate [rad/s], acceleration [rad/s^2]."""

    min_position: float
    max_position: float
    max_velocity: float
    max_acceleration: float

    def __post_init__(self) -> None:
        values = (self.min_position, self.max_position, self.max_velocity, self.max_acceleration)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("move limits must be finite")
        if self.min_position >= self.max_position:
            raise ValueError("min_position must be below max_position")
        if self.max_velocity <= 0.0 or self.max_acceleration <= 0.0:
            raise ValueError("velocity and acceleration limits must be > 0")


@dataclass(frozen=True)
class TrajectoryPoint:
    """The part of a trajectory_msgs/JointTrajectoryPoint that a hub move uses."""

    positions: Sequence[float]
    time_from_start: float


def command_result(command: Callable[[], HubMove]) -> tuple[bool, str]:
    """Run a move command; (True, "accepted: ...") or (False, the rejection's message): the
    answer both nodes give, word for word. A shaped move's duration is the whole, first to last
    setpoint, with what the shaper added."""
    try:
        move = command()
    except MoveRejected as exc:
        return False, str(exc)
    text = (f"accepted: {math.degrees(move.start):.3f} -> {math.degrees(move.target):.3f} deg "
            f"in {move.duration:g} s")
    if isinstance(move, ShapedMove):
        text += (f" (the {move.base.duration:g} s 3-4-5 move with the "
                 f"{move.shaper.describe()}: +{move.shaper.delay:.4g} s)")
    return True, text


def require_enabled(enabled: bool) -> None:
    """Moves need torque: raise :class:`MoveRejected` when it is off."""
    if not enabled:
        raise MoveRejected("rejected: torque is off; call hub/enable first")


def validate_move(start: float, target: float, duration: float, limits: MoveLimits,
                  moving: bool, shaper: ShaperSpec | None = None) -> HubMove:
    """Return the 3-4-5 move from ``start`` to ``target`` in ``duration`` (convolved with
    ``shaper``'s impulses if given) or raise :class:`MoveRejected`; the rate and acceleration
    limits hold on the curve that runs."""
    if moving:
        raise MoveRejected("rejected: a move is already running; wait for hub/moving to fall "
                           "or call hub/stop")
    for name, value in (("target", target), ("duration", duration), ("present angle", start)):
        if not math.isfinite(value):
            raise MoveRejected(f"rejected: {name} is not finite ({value})")
    if duration <= 0.0:
        raise MoveRejected(f"rejected: duration must be > 0 s, got {duration:g} s")
    if not MIN_DURATION_S <= duration <= MAX_DURATION_S:
        # outside these the limits' arithmetic itself breaks down (found by the fuzz tests)
        raise MoveRejected(f"rejected: duration {duration:g} s is outside "
                           f"[{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s")
    if not limits.min_position <= target <= limits.max_position:
        raise MoveRejected(
            f"rejected: target {math.degrees(target):.3f} deg is outside the position limits "
            f"[{math.degrees(limits.min_position):.3f}, "
            f"{math.degrees(limits.max_position):.3f}] deg")
    move = Move345.to_target(start, target, duration)
    run = shaped(move, shaper)
    if isinstance(run, ShapedMove):
        what = f"the {run.shaper.kind}-shaped move's peak"
        if run.peak_rate > limits.max_velocity:
            raise MoveRejected(
                f"rejected: {what} rate {run.peak_rate:.4g} rad/s exceeds the velocity limit "
                f"{limits.max_velocity:.4g} rad/s; use a longer move.duration_s")
        if run.peak_accel > limits.max_acceleration:
            raise MoveRejected(
                f"rejected: {what} acceleration {run.peak_accel:.4g} rad/s^2 exceeds the "
                f"acceleration limit {limits.max_acceleration:.4g} rad/s^2; use a longer "
                "move.duration_s")
        return run
    if move.peak_rate > limits.max_velocity:
        raise MoveRejected(
            f"rejected: peak rate 1.875*d/T = {move.peak_rate:.4g} rad/s exceeds the velocity "
            f"limit {limits.max_velocity:.4g} rad/s; use a duration of at least "
            f"{1.875 * abs(move.delta) / limits.max_velocity:.4g} s")
    if move.peak_accel > limits.max_acceleration:
        t_min = math.sqrt(move.peak_accel * duration**2 / limits.max_acceleration)
        raise MoveRejected(
            f"rejected: peak acceleration 5.7735*d/T^2 = {move.peak_accel:.4g} rad/s^2 exceeds "
            f"the acceleration limit {limits.max_acceleration:.4g} rad/s^2; use a duration of "
            f"at least {t_min:.4g} s")
    return move


def validate_trajectory(joint_names: Sequence[str], points: Sequence[TrajectoryPoint],
                        start: float, limits: MoveLimits, moving: bool) -> HubMove:
    """Validate the contents of a ``hub/trajectory`` message and return its move.

    The last point carries the target angle; its ``time_from_start`` is the move's duration.
    """
    if len(joint_names) != 1 or joint_names[0] != JOINT_NAME:
        raise MoveRejected(f"rejected: joint_names must be ['{JOINT_NAME}'], got "
                           f"{list(joint_names[:4])!r}" + (" ..." if len(joint_names) > 4 else ""))
    if len(points) != 1:
        raise MoveRejected(f"rejected: the trajectory has {len(points)} points; a hub move is "
                           "one point (positions[0] = target, time_from_start = duration)")
    point = points[0]
    if len(point.positions) != 1:
        raise MoveRejected(f"rejected: the point must hold exactly one position, got "
                           f"{len(point.positions)}")
    return validate_move(start, float(point.positions[0]), float(point.time_from_start), limits,
                         moving)


def shaper_from_parameters(kind: str, hz: float, zeta: float,
                           model_modes: Callable[[], Sequence[tuple[float, float]] | None],
                           more_hz: Sequence[float] = (),
                           more_zeta: Sequence[float] = ()) -> ShaperSpec | None:
    """The shaper of ``move.shaper`` / ``move.shaper_hz`` / ``move.shaper_zeta`` and the further
    modes of ``move.shaper_more_hz`` / ``move.shaper_more_zeta``: none, or for the modes given,
    or (``move.shaper_hz`` 0) for the modes of the node's own model (``model_modes()``:
    (Hz, damping ratio) of each, or None: hub_driver has none, so there they must be given)."""
    if kind == "none":
        return None
    if hz == 0.0:
        modes = model_modes()
        if modes is None:
            raise MoveRejected(
                f"rejected: move.shaper {kind} needs move.shaper_hz here (this node has no model "
                "of the link; `flm shape --pairs P --payload KG` prints the modes to give)")
        (hz, zeta), *rest = modes
        more = tuple(rest)
    else:
        if more_zeta and len(more_zeta) != len(more_hz):
            raise MoveRejected(
                f"rejected: move.shaper_more_zeta has {len(more_zeta)} damping ratios for "
                f"{len(more_hz)} modes of move.shaper_more_hz (give one each, or none)")
        more = tuple(zip(more_hz, more_zeta or [0.0] * len(more_hz), strict=True))
    try:
        return ShaperSpec(kind, hz, zeta, more)
    except ValueError as exc:
        raise MoveRejected(f"rejected: {exc}") from exc


class CommandGate:
    """The rate limit both hub nodes put in front of their commands: a command of a kind
    (``motion``: hub/move and hub/trajectory; ``enable``; ``reboot``) less than
    ``min_interval_s`` after the last one of its kind that was admitted is refused, so that a
    flood from the network cannot toggle or drive the hub. hub/stop is never limited.
    Thread-safe; ``min_interval_s`` 0 admits everything."""

    KINDS = ("motion", "enable", "reboot")

    def __init__(self, min_interval_s: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(min_interval_s) and min_interval_s >= 0.0):
            raise ValueError(f"min_interval_s must be finite and >= 0, got {min_interval_s}")
        self.min_interval_s = min_interval_s
        self._clock = clock
        self._last = dict.fromkeys(self.KINDS, -math.inf)
        self._lock = threading.Lock()
        self.refused = 0

    def admit(self, kind: str, what: str) -> None:
        """Raise :class:`MoveRejected` when ``what`` (of ``kind``) comes too soon."""
        with self._lock:
            now = self._clock()
            since = now - self._last[kind]
            if since < self.min_interval_s:
                self.refused += 1
                raise MoveRejected(
                    f"rejected: {what} {since:.3f} s after the last one; at most one per "
                    f"{self.min_interval_s:g} s (parameter commands.min_interval_s)")
            self._last[kind] = now
