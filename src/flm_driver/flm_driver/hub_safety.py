"""The arm's safety state and its one owner: a pure step from (state, event) to (state, actions).

Whether the arm is armed, which angle it holds, whether its torque is on and whether a fault is
latched is decided here and nowhere else (as a ros2_control hardware component's lifecycle is
one state machine). The control loop (flm_driver.hub_control), the supervisor and the node only
feed events in (a control cycle's tick, the servo's reply or its silence, a command, a torque
read-back) and carry the actions out (a setpoint to the bus, torque on or off, a log line).
No I/O, no clock, no threads: tested exhaustively by property (test_hub_safety.py).

The rules it keeps, whatever the order of events:
- a move runs only while armed; disarming or any fault ends it;
- disarmed, the setpoint is the hold angle with the trigger low, and the hold follows the hub,
  so that arming never makes the goal jump;
- the torque the state reports is what the servo last reported or took; an action that turns it
  off always reads it back, and a servo that does not answer leaves it ``None`` (unknown) with a
  torque-off pending for when it answers again: the state never says "off" for a servo that may
  be on;
- a fault disarms and stays latched until the servo has been rebooted;
- a controlled move's streamed setpoints (hub/setpoint_stream) reach the goal only through
  flm_common.setpoint_stream's rules (refused ones are counted, a stopped stream falls back to
  the move's own curve, blending the correction out); disarming, stopping or any fault ends
  the stream with the move.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from flm_common.errors import MoveRejected
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import HubMove, MoveLimits, require_enabled, validate_move
from flm_common.setpoint_stream import (
    StreamedSetpoint,
    StreamRules,
    StreamState,
    accept,
    correction_at,
    counts_text,
    end_window,
)

__all__ = [
    "Action",
    "Arm",
    "Disarm",
    "Event",
    "Exit",
    "Log",
    "MoveCommand",
    "MoveEnded",
    "Rebooted",
    "Refused",
    "Replied",
    "ReplyLost",
    "SafetyRules",
    "SafetyState",
    "Setpoint",
    "Started",
    "StopCommand",
    "StreamRefused",
    "Streamed",
    "Tick",
    "TorqueOff",
    "TorqueOn",
    "TorqueOnFailed",
    "TorqueReport",
    "TorqueTaken",
    "Unplugged",
    "step",
]

#: why torque is being turned off: it decides what the read-back's report says
TorqueOffReason = Literal["fault", "answers_again", "disarm", "exit"]


@dataclass(frozen=True)
class SafetyRules:
    """What the step needs beyond the state: the grid and the fault thresholds."""

    period: float  # the control period [s]
    limits: MoveLimits
    #: control cycles in a row without a reply that latch a fault ...
    max_consecutive_failures: int = 3
    #: ... when the silence has lasted this long [s]
    min_silence_s: float = 0.05
    #: a controlled move's stream rules (None: hub/setpoint_stream is not taken)
    stream: StreamRules | None = None


@dataclass(frozen=True)
class SafetyState:
    """Everything that decides what the arm may do. Angles in the hub frame [rad]."""

    armed: bool = False  # torque on (as commanded) and moves accepted
    #: Torque Enable as the servo last reported or took it (None: unknown: not read yet, or it
    #: did not answer)
    torque: bool | None = None
    fault: str | None = None  # latched until a reboot
    hold: float = 0.0  # the goal while no move runs
    position: float = 0.0  # the hub angle last read
    last_goal: float = 0.0  # the last setpoint put out
    move: HubMove | None = None
    move_slot: int | None = None  # the grid slot of the move's first setpoint (None: not yet)
    abort: bool = False  # hub/stop asked: the move ends at the next tick
    torque_off_pending: bool = False  # after a silence: turn torque off once it answers
    failures: int = 0  # control cycles in a row without a reply
    silent_since: float = 0.0  # when the present run of failures began [s, loop clock]
    aborted_moves: int = 0
    #: a controlled move's stream (None: no controlled move), its first slot and how long it
    #: takes setpoints (the move and the tail after it) [s]
    stream: StreamState | None = None
    stream_slot: int | None = None
    stream_until: float = 0.0
    #: what the last controlled move's stream did (kept after it, for /diagnostics)
    last_stream: StreamState | None = None

    @property
    def moving(self) -> bool:
        """Whether a move runs."""
        return self.move is not None


# -- events ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Started:
    """The loop starts (activate, or after a reboot): the hub read at ``position``; ``arm``:
    armed at once (tests, tools), as by :class:`Arm`."""

    position: float
    torque: bool | None
    arm: bool = False


@dataclass(frozen=True)
class Tick:
    """A control cycle on grid slot ``slot``; ``late``: it woke over half a period late."""

    slot: int
    late: bool


@dataclass(frozen=True)
class Replied:
    """The servo answered this cycle's read."""

    position: float
    hardware_error: int
    hardware_error_text: str = ""
    now: float = 0.0


@dataclass(frozen=True)
class ReplyLost:
    """This cycle's read had no valid reply (after its retry)."""

    now: float
    text: str


@dataclass(frozen=True)
class Unplugged:
    """The adapter is gone: the loop ends."""

    text: str


@dataclass(frozen=True)
class Arm:
    """hub/enable true, with the hub just read at ``position``."""

    position: float


@dataclass(frozen=True)
class Disarm:
    """hub/enable false."""


@dataclass(frozen=True)
class Exit:
    """The loop has ended (deactivate, shutdown): trigger low, torque off if ``torque_off``."""

    torque_off: bool


@dataclass(frozen=True)
class MoveCommand:
    """hub/move (or a trajectory): from the held angle to ``target`` in ``duration``."""

    target: float
    duration: float
    shaper: ShaperSpec | None = None
    #: a controlled move: it takes hub/setpoint_stream's setpoints (needs rules.stream)
    controlled: bool = False


@dataclass(frozen=True)
class Streamed:
    """A setpoint from hub/setpoint_stream, arrived at ``now_slots`` (the loop's clock in
    control periods since its grid's origin)."""

    setpoint: StreamedSetpoint
    now_slots: float


@dataclass(frozen=True)
class StopCommand:
    """hub/stop."""


@dataclass(frozen=True)
class TorqueReport:
    """Torque Enable read back after a :class:`TorqueOff` (None: no reply)."""

    on: bool | None
    reason: TorqueOffReason


@dataclass(frozen=True)
class TorqueTaken:
    """A :class:`TorqueOn` write was answered: armed."""


@dataclass(frozen=True)
class TorqueOnFailed:
    """A :class:`TorqueOn` write got no reply: the servo may or may not have taken it."""

    text: str


@dataclass(frozen=True)
class Rebooted:
    """The servo was rebooted and configured again; Torque Enable reads ``torque``."""

    torque: bool | None


Event = (Started | Tick | Replied | ReplyLost | Unplugged | Arm | Disarm | Exit | MoveCommand
         | StopCommand | TorqueReport | TorqueTaken | TorqueOnFailed | Rebooted | Streamed)


# -- actions --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Setpoint:
    """Write the goal (hub frame) and the trigger; ``reference`` while a move runs."""

    goal: float
    trigger: bool
    reference: tuple[float, float, float] | None = None
    #: a fault's hold: sent if the bus still answers, its failure not a new event
    quiet: bool = False


@dataclass(frozen=True)
class TorqueOn:
    """Write Torque Enable = 1 (arming): a :class:`TorqueTaken`, or :class:`TorqueOnFailed`."""


@dataclass(frozen=True)
class TorqueOff:
    """Write Torque Enable = 0 (a refusal ignored) and read it back: a :class:`TorqueReport`."""

    reason: TorqueOffReason


@dataclass(frozen=True)
class Log:
    """A line to log."""

    level: Literal["warning", "error"]
    text: str


@dataclass(frozen=True)
class Refused:
    """A command refused, with the answer to give."""

    text: str


@dataclass(frozen=True)
class StreamRefused:
    """A streamed setpoint refused (counted in the state), with why (setpoint_stream.REFUSALS)."""

    reason: str


@dataclass(frozen=True)
class MoveEnded:
    """A command's outcome: the move accepted (``move``) or the stop that ended one."""

    move: HubMove | None


Action = Setpoint | TorqueOn | TorqueOff | Log | Refused | MoveEnded | StreamRefused

_replace = dataclasses.replace


def _latch(state: SafetyState, text: str, **changes: object) -> SafetyState:
    """Any fault: the move ends, the hub is held where it was read, disarmed."""
    return _replace(_end_stream(state), fault=text, armed=False, move=None, move_slot=None,
                    abort=False, hold=state.position,
                    aborted_moves=state.aborted_moves + (state.move is not None), **changes)


def _end_stream(state: SafetyState) -> SafetyState:
    """A controlled move's stream ends (the move stopped, disarmed, a fault): kept for the
    diagnostics."""
    if state.stream is None:
        return state
    return _replace(state, stream=None, stream_slot=None, last_stream=state.stream)


def step(rules: SafetyRules, state: SafetyState,
         event: Event) -> tuple[SafetyState, tuple[Action, ...]]:
    """The new state and the actions to carry out, in order, for one event."""
    if isinstance(event, Tick):
        return _tick(rules, state, event)
    if isinstance(event, Replied):
        return _replied(state, event)
    if isinstance(event, ReplyLost):
        failures = state.failures + 1
        since = event.now if failures == 1 else state.silent_since
        if failures >= rules.max_consecutive_failures and \
                event.now - since >= rules.min_silence_s:
            text = (f"{failures} control cycles in a row without a reply ({event.text}); "
                    "move aborted, holding position; torque: unknown until the servo answers")
            new = _latch(state, text, torque=None, torque_off_pending=True, failures=0)
            return new, (Log("error", text), Setpoint(new.hold, False, quiet=True))
        return _replace(state, failures=failures, silent_since=since), ()
    if isinstance(event, Unplugged):
        text = f"the bus failed: {event.text}"
        return _latch(state, text, torque=None, torque_off_pending=True), (Log("error", text),)
    if isinstance(event, TorqueReport):
        return _torque_report(state, event)
    if isinstance(event, TorqueOnFailed):
        # the write may have landed: the arm is not armed, its torque is not known
        new = _replace(_end_stream(state), armed=False, torque=None, torque_off_pending=True,
                       move=None, move_slot=None, abort=False)
        return new, (Refused(f"rejected: {event.text}; disarmed, torque unknown until the "
                             "servo answers"),)
    if isinstance(event, Started):
        new = _replace(state, armed=False, torque=event.torque, hold=event.position,
                       position=event.position, last_goal=event.position, move=None,
                       move_slot=None, abort=False, failures=0,
                       torque_off_pending=event.torque is None or state.torque_off_pending)
        if event.arm:
            return step(rules, new, Arm(event.position))
        return new, (Setpoint(new.hold, False),)
    if isinstance(event, Arm):
        if state.fault is not None:
            return state, (Refused(f"rejected: the driver is in fault ({state.fault}); call "
                                   "hub/reboot"),)
        if state.armed:
            # nothing goes to the bus: re-arming mid-move would hold the present position and
            # drop the trigger for a cycle
            return state, ()
        # armed only once the servo took the torque (TorqueTaken): a hold that did not reach
        # it stops the arming before torque goes on, so the servo never jumps to an old goal
        new = _replace(state, hold=event.position, position=event.position,
                       last_goal=event.position)
        return new, (Setpoint(new.hold, False), TorqueOn())
    if isinstance(event, TorqueTaken):
        return _replace(state, armed=True, torque=True, torque_off_pending=False), ()
    if isinstance(event, Streamed):
        return _streamed(rules, state, event)
    if isinstance(event, Disarm | Exit):
        # a running move ends where its last setpoint went, not at the older reading
        ended = _replace(_end_stream(state), move=None, move_slot=None, abort=False,
                         hold=state.last_goal if state.move is not None else state.hold,
                         aborted_moves=state.aborted_moves + (state.move is not None))
        if isinstance(event, Disarm):
            return _replace(ended, armed=False), (TorqueOff("disarm"),)
        held = Setpoint(ended.hold, False, quiet=True)
        if not event.torque_off:
            return ended, (held,)
        return _replace(ended, armed=False), (held, TorqueOff("exit"))
    if isinstance(event, MoveCommand):
        return _move_command(rules, state, event)
    if isinstance(event, StopCommand):
        if state.move is None and state.stream is not None:
            # the tail of a controlled move: hold where the goal is now
            return _replace(_end_stream(state), hold=state.last_goal), (MoveEnded(None),)
        if state.move is None:
            return state, ()
        return _replace(state, abort=True), (MoveEnded(None),)
    if isinstance(event, Rebooted):
        new = _replace(_end_stream(state), fault=None, armed=False, hold=state.position,
                       move=None, move_slot=None, abort=False, failures=0, torque=event.torque,
                       torque_off_pending=event.torque is not False)
        return new, ()
    raise TypeError(f"not an event: {event!r}")


def _move_command(rules: SafetyRules, state: SafetyState,
                  event: MoveCommand) -> tuple[SafetyState, tuple[Action, ...]]:
    if state.fault is not None:
        return state, (Refused(f"rejected: the driver is in fault ({state.fault}); call "
                               "hub/reboot"),)
    try:
        require_enabled(state.armed)
        move = validate_move(state.hold, event.target, event.duration, rules.limits,
                             state.moving, event.shaper)
        if event.controlled and rules.stream is None:
            raise MoveRejected("rejected: a controlled move needs stream.enabled (the driver "
                               "takes no hub/setpoint_stream)")
        if state.stream is not None:
            raise MoveRejected("rejected: the last controlled move is still settling under "
                               "its controller")
    except MoveRejected as exc:
        return state, (Refused(str(exc)),)
    new = _replace(state, move=move, move_slot=None, abort=False)
    if event.controlled and rules.stream is not None:
        new = _replace(new, stream=StreamState(), stream_slot=None,
                       stream_until=move.duration + rules.stream.tail_s)
    return new, (MoveEnded(move),)


def _streamed(rules: SafetyRules, state: SafetyState,
              event: Streamed) -> tuple[SafetyState, tuple[Action, ...]]:
    """A streamed setpoint: taken into the controlled move's stream, or refused and counted."""
    if rules.stream is None or state.stream is None or state.stream_slot is None or \
            not state.armed:
        # nothing to correct: counted on the last stream (the diagnostics' refusals)
        last = state.last_stream or StreamState()
        return _replace(state, last_stream=last._refuse("not_streaming")), \
            (StreamRefused("not_streaming"),)
    now = (event.now_slots - state.stream_slot) * rules.period
    sp = event.setpoint
    curve = _curve(state, sp.move_time)
    stream, reason = accept(rules.stream, state.stream, sp, curve, now)
    new = _replace(state, stream=stream)
    return new, (() if reason is None else (StreamRefused(reason),))


def _curve(state: SafetyState, t: float) -> tuple[float, float, float]:
    """The controlled move's own curve at move time ``t`` (the hold after it)."""
    if state.move is not None:
        return state.move.at(t)
    return state.hold, 0.0, 0.0


def _tick(rules: SafetyRules, state: SafetyState,
          event: Tick) -> tuple[SafetyState, tuple[Action, ...]]:
    logs: tuple[Action, ...] = ()
    if state.move is not None and state.abort:
        # the move's last setpoint, where the hub is within a cycle: the goal stops there rather
        # than stepping back to the last (older) reading, which a loaded host may leave more
        # than a cycle behind
        state = _replace(_end_stream(state), move=None, move_slot=None, abort=False,
                         hold=state.last_goal, aborted_moves=state.aborted_moves + 1)
        logs = (Log("warning", "move aborted by hub/stop"),)
    if state.stream is not None and ((state.move is None and state.stream_slot is None)
                                     or not state.armed):
        state = _end_stream(state)  # the move ended before its first setpoint, or disarmed
    move = state.move
    if move is None or not state.armed:
        if state.stream is not None:
            return _stream_tick(rules, state, event.slot, logs, state.hold, None, False)
        # disarmed or idle: hold, trigger low (a move cannot outlive arming: belt and braces)
        state = _replace(state, move=None, move_slot=None, last_goal=state.hold)
        return state, (*logs, Setpoint(state.hold, False))
    first = state.move_slot
    if first is None:
        if event.late:
            # a late cycle: the move starts on the next slot, on time, so the trigger does too
            state = _replace(state, last_goal=state.hold)
            return state, (*logs, Setpoint(state.hold, False))
        first = event.slot
    # the curve sampled on the grid, not at the cycle's (jittery) wake-up
    elapsed = (event.slot - first) * rules.period
    reference = move.at(elapsed)
    # the last setpoint (t >= T, to the grid's rounding) lowers the trigger and ends the move
    trigger = elapsed < move.duration - 1e-9
    if trigger:
        state = _replace(state, move_slot=first, last_goal=reference[0])
    else:
        state = _replace(state, move=None, move_slot=None, hold=move.target,
                         last_goal=reference[0])
    if state.stream is not None:
        if state.stream_slot is None:
            state = _replace(state, stream_slot=first)
        return _stream_tick(rules, state, event.slot, logs, reference[0], reference, trigger)
    return state, (*logs, Setpoint(reference[0], trigger, reference))


def _stream_tick(rules: SafetyRules, state: SafetyState, slot: int, logs: tuple[Action, ...],
                 goal: float, reference: tuple[float, float, float] | None,
                 trigger: bool) -> tuple[SafetyState, tuple[Action, ...]]:
    """A cycle of a controlled move: the move's goal plus the stream's correction; the stream
    falls back when the controller stops, and ends, blended out, after its tail."""
    assert rules.stream is not None and state.stream is not None
    assert state.stream_slot is not None
    t = (slot - state.stream_slot) * rules.period
    stream = state.stream
    if t >= state.stream_until - 1e-9 and stream.blend is None:
        # the controlled window is over: the correction goes back to zero, within the limits
        stream = end_window(rules.stream, stream, t)
        assert stream.blend is not None
        logs = (*logs, Log("warning", f"controlled move: {state.stream_until:.3f} s over "
                                      f"({counts_text(stream)}); the correction "
                                      f"{math.degrees(stream.blend.angle):.3f} deg is blended "
                                      f"out in {stream.blend.duration:.3f} s"))
    stream, correction, reason = correction_at(rules.stream, stream, t)
    if reason is not None:
        assert stream.blend is not None
        logs = (*logs, Log("warning", f"controller fallback at {t:.3f} s: {reason}; the "
                                      "move goes on along its own curve, the correction "
                                      f"({math.degrees(correction[0]):.3f} deg) blended out "
                                      f"in {stream.blend.duration:.3f} s ({counts_text(stream)})"))
    goal = goal + correction[0]
    state = _replace(state, stream=stream, last_goal=goal)
    if stream.blend is not None and t >= stream.blend.end and state.move is None:
        state = _replace(_end_stream(state), hold=goal)
    return state, (*logs, Setpoint(goal, trigger, reference))


def _replied(state: SafetyState, event: Replied) -> tuple[SafetyState, tuple[Action, ...]]:
    actions: tuple[Action, ...] = ()
    state = _replace(state, position=event.position, failures=0)
    if state.torque_off_pending:
        # the servo answers again after a loss: what a fault means, torque off
        state = _replace(state, torque_off_pending=False)
        actions = (TorqueOff("answers_again"),)
    if not state.armed and state.move is None:
        # disarmed: the goal follows the hub, so that arming never makes it jump
        state = _replace(state, hold=state.position)
    if event.hardware_error and state.fault is None:
        # a fault disarms: torque off, whether or not the error is one the servo shuts down
        # for; the read-back's report completes the fault's text
        state = _latch(state, event.hardware_error_text or
                       f"hardware error {event.hardware_error:#04x}")
        actions = (*actions, TorqueOff("fault"), Setpoint(state.hold, False, quiet=True))
    return state, actions


_TORQUE_WORDS = {False: "torque off", True: "torque still ON (the servo refused to turn it off)",
                 None: "torque unknown (no reply)"}


def _torque_report(state: SafetyState,
                   event: TorqueReport) -> tuple[SafetyState, tuple[Action, ...]]:
    on = event.on
    # unknown stays pending: it is turned off when the servo answers again
    state = _replace(state, torque=on, torque_off_pending=on is None)
    if on is not False:
        state = _replace(state, armed=False, move=None, move_slot=None, abort=False)
    if event.reason == "fault":
        text = f"{state.fault}: {_TORQUE_WORDS[on]} (read back); call hub/reboot"
        return _replace(state, fault=text), (Log("error", text),)
    if event.reason == "answers_again":
        if on is False:
            return state, (Log("warning", "the servo answers again: torque turned off "
                                          "(read back)"),)
        return state, (Log("error", "the servo answers again but its torque could not be "
                                    f"turned off (Torque Enable reads "
                                    f"{'on' if on else 'nothing'}): power it off"),)
    if on is False:
        return state, ()
    text = ("torque off failed: Torque Enable reads "
            f"{'on' if on else 'nothing (no reply)'}; disarmed")
    return state, (Log("error", text), Refused(f"rejected: {text}"))
