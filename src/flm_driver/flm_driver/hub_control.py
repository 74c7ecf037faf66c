"""hub_driver's control loop: the 3-4-5 setpoints streamed at the control rate from one thread
on a monotonic clock, the trigger raised with the first setpoint and lowered with the last, the
servo's state read back every cycle, and the fault reactions. No rclpy: the node maps samples to
topics and commands to calls.

What the arm may do (armed, hold, torque, fault, the move's setpoints) is decided by
:func:`flm_driver.hub_safety.step` alone: this module feeds it each cycle's tick and reply and
each command, and carries its actions out on the bus.

Fault reactions (documented in docs/hub_driver.md and docs/faults.md):
- a sync read without a valid reply is retried once in the same cycle and counted;
  ``max_consecutive_failures`` failed cycles in a row lasting ``min_silence_s`` abort a move
  (hold the last position read, trigger low) and latch a fault: a busy PC that misses a few
  replies is not a lost servo;
- a hardware error bit (the Alert condition) stops the move and latches a fault naming it; the
  servo has turned its torque off; ``hub/reboot`` (reboot + clear) is the way back;
- an unplugged adapter ends the loop with a fault; the node's next configure reopens the port.

Schedule: setpoints go out on a fixed grid of the control period. A cycle that comes more than a
period late (a stall of the PC) drops the slots it missed instead of shifting the grid, so a move
keeps its duration: the curve is sampled at each slot's own instant, and the last setpoint (the
first slot at or past the move's end) still lowers the trigger on time. A move starts on the first
slot whose cycle is on time (within half a period), so that the trigger rises on time too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import HubMove, MoveLimits, MoveRejected
from flm_common.realtime import Scheduling, ask_for_fifo
from flm_common.setpoint_stream import StreamedSetpoint, StreamRules
from flm_driver import hub_safety as safety
from flm_driver.hub_bus import BusError, BusUnplugged, HubBus, HubState, describe_hardware_error
from flm_driver.hub_safety import Action, SafetyState

__all__ = ["ControlSettings", "HubController", "LoopStats", "Sample"]


@dataclass(frozen=True)
class ControlSettings:
    """The control loop's settings: rate, the hub's zero, the fault thresholds, the thread's
    priority."""

    rate_hz: float = 250.0
    #: the servo angle [rad] that is the hub's zero: hub angle = servo angle - zero
    zero: float = 0.0
    max_consecutive_failures: int = 3
    #: ... and the silence must have lasted this long [s] on the loop's clock: a busy PC misses
    #: a few replies in a row (each read a few ms), a lost servo stays silent
    min_silence_s: float = 0.05
    #: SCHED_FIFO priority the loop's thread asks for as it starts (0: none; flm_common.realtime)
    thread_priority: int = 0
    #: a controlled move's stream rules (None: hub/setpoint_stream is not taken); the period
    #: and limits in them are the loop's
    stream: StreamRules | None = None


@dataclass(frozen=True)
class Sample:
    """One control cycle, in the hub frame (rad, rad/s, N m)."""

    t: float  # clock time the read went out: when the servo sampled its state
    position: float
    velocity: float
    effort: float
    reference: tuple[float, float, float] | None  # while moving: angle, rate, acceleration
    moving: bool
    trigger: bool
    setpoint_t: float = math.nan  # clock time this cycle's setpoint had been written


@dataclass
class LoopStats:
    """The loop's counters and its last periods and CPU times (for /diagnostics and the
    benchmark)."""

    cycles: int = 0
    read_failures: int = 0  # sync reads without a valid reply (each retried once)
    retries_recovered: int = 0
    dropped_slots: int = 0  # grid slots skipped because a cycle came more than a period late

    def __post_init__(self) -> None:
        self.periods: deque[float] = deque(maxlen=5000)
        self.cycle_cpu: deque[float] = deque(maxlen=5000)


class HubController:
    """The control loop and the commands into it; the arm's safety state is
    :mod:`flm_driver.hub_safety`'s, which this only feeds and carries out."""

    def __init__(self, bus: HubBus, settings: ControlSettings, limits: MoveLimits,
                 on_sample: Callable[[Sample], None],
                 on_event: Callable[[str, str], None] = lambda level, text: None,
                 clock: Clock = SYSTEM_CLOCK) -> None:
        if not (math.isfinite(settings.rate_hz) and 1.0 <= settings.rate_hz <= 2000.0):
            raise ValueError(f"control rate must be 1-2000 Hz, got {settings.rate_hz}")
        self.bus = bus
        self.settings = settings
        #: what the loop's thread runs with, once it started
        self.scheduling: Scheduling | None = None
        self.limits = limits
        self.clock = clock
        self.period = 1.0 / settings.rate_hz
        stream = None
        if settings.stream is not None:
            stream = dataclasses.replace(settings.stream, period_s=self.period, limits=limits)
        self.rules = safety.SafetyRules(self.period, limits, settings.max_consecutive_failures,
                                        settings.min_silence_s, stream)
        self._on_sample = on_sample
        self._on_event = on_event
        # the safety state: replaced, never changed, by hub_safety.step under this lock
        self._lock = threading.Lock()
        self._state = SafetyState()
        # the SDK's port is not thread-safe: every transaction, the loop's and the node's, holds
        # it; taken before the state's lock, never after
        self.bus_lock = threading.Lock()
        self.stats = LoopStats()
        #: called with (send time, hub angle, trigger) of each setpoint as it goes out, when
        #: set (tests: what the loop sent); None in the node, which keeps nothing per cycle
        self.on_setpoint: Callable[[float, float, bool], None] | None = None
        self._running = False
        self._thread: threading.Thread | None = None
        self._origin = 0.0
        #: streamed setpoints refused, by reason (hub_safety.StreamRefused), for /diagnostics
        self.stream_refused: dict[str, int] = {}
        #: each streamed setpoint's laser stamp to its first cycle on the wire [s]
        self.stream_latency: deque[float] = deque(maxlen=5000)
        self._stream_stamp_ns = 0  # the newest taken setpoint's laser stamp, not yet sent

    # -- the safety state, read-only -----------------------------------------------------------
    @property
    def state(self) -> SafetyState:
        """The arm's safety state (flm_driver.hub_safety), as the last step left it."""
        return self._state

    @property
    def moving(self) -> bool:
        """Whether a move runs."""
        return self._state.move is not None

    @property
    def enabled(self) -> bool:
        """Armed: torque on and moves accepted."""
        return self._state.armed

    @property
    def hold(self) -> float:
        """The hub angle held while no move runs [rad]."""
        return self._state.hold

    @property
    def position(self) -> float:
        """The hub angle last read [rad]."""
        return self._state.position

    @property
    def fault(self) -> str | None:
        """The latched fault, if any (cleared by a reboot)."""
        return self._state.fault

    @property
    def torque_on(self) -> bool | None:
        """Torque Enable as the servo last reported or took it (None: unknown, it does not
        answer); /diagnostics says this, not what the driver meant."""
        return self._state.torque

    # -- stepping the state and carrying out its actions ---------------------------------------
    def _apply(self, event: safety.Event) -> tuple[Action, ...]:
        with self._lock:
            self._state, actions = safety.step(self.rules, self._state, event)
        return actions

    def _carry_out(self, actions: tuple[Action, ...]) -> list[Action]:
        """Put the bus actions on the bus (the caller holds the bus's lock) and feed their
        read-backs back in; the rest (logs, answers) is returned, for after the lock. A
        setpoint that does not reach the servo ends the list (BusError): what followed it
        (torque on after a hold) must not happen without it."""
        rest: list[Action] = []
        zero = self.settings.zero
        for action in actions:
            if isinstance(action, safety.Setpoint):
                try:
                    self.bus.send(zero + action.goal, action.trigger)
                except BusError:
                    if not action.quiet:
                        raise
            elif isinstance(action, safety.TorqueOn):
                try:
                    self.bus.set_torque(True)
                except BusError as exc:
                    rest += self._carry_out(self._apply(safety.TorqueOnFailed(str(exc))))
                else:
                    rest += self._carry_out(self._apply(safety.TorqueTaken()))
            elif isinstance(action, safety.TorqueOff):
                # a latched error may refuse the write: the read says where it stands
                with contextlib.suppress(BusError):
                    self.bus.set_torque(False)
                try:
                    on: bool | None = self.bus.torque_enabled()
                except BusError:
                    on = None
                rest += self._carry_out(self._apply(safety.TorqueReport(on, action.reason)))
            else:
                rest.append(action)
        return rest

    def _answer(self, rest: list[Action]) -> HubMove | None:
        """Log the logs; raise a refusal; the accepted move, if one was."""
        move = None
        refused = None
        for action in rest:
            if isinstance(action, safety.Log):
                self._on_event(action.level, action.text)
            elif isinstance(action, safety.Refused):
                refused = action.text
            elif isinstance(action, safety.MoveEnded):
                move = action.move
        if refused is not None:
            raise MoveRejected(refused)
        return move

    # -- commands (any thread) -------------------------------------------------------------
    def command_move(self, target: float, duration: float, shaper: ShaperSpec | None = None,
                     controlled: bool = False) -> HubMove:
        """Validate (flm_common.move_validation) and start a move from the held angle at the
        next cycle; ``controlled``: it takes hub/setpoint_stream's setpoints. Raises
        MoveRejected with the caller's message."""
        move = self._answer(list(self._apply(safety.MoveCommand(target, duration, shaper,
                                                                controlled))))
        assert move is not None  # accepted, or refused above
        return move

    def stream(self, setpoint: StreamedSetpoint) -> str | None:
        """A setpoint from hub/setpoint_stream (any thread): taken into the controlled move (the
        next cycle drives it), or refused: the reason (counted)."""
        now_slots = (self.clock.monotonic() - self._origin) / self.period
        for action in self._apply(safety.Streamed(setpoint, now_slots)):
            if isinstance(action, safety.StreamRefused):
                self.stream_refused[action.reason] = self.stream_refused.get(action.reason,
                                                                             0) + 1
                return action.reason
        self._stream_stamp_ns = setpoint.stamp_ns
        return None

    def stop(self) -> bool:
        """Abort a running move at the next cycle and hold where the hub is. True if one ran."""
        return any(isinstance(a, safety.MoveEnded) for a in self._apply(safety.StopCommand()))

    def arm(self, on: bool) -> None:
        """Arm: hold where the hub is, then torque on, and accept moves; disarm: stop a move,
        torque off (read back). Between two cycles of the loop. MoveRejected says why not."""
        with self.bus_lock:
            if on:
                reading, _ = self._read_with_retry(self.bus.setup_attempts)
                hub = reading.position - self.settings.zero
                rest = self._carry_out(self._apply(safety.Arm(hub)))
            else:
                rest = self._carry_out(self._apply(safety.Disarm()))
        self._answer(rest)

    def leave_safe(self, torque_off: bool) -> None:
        """After the loop: hold, trigger low, and torque off (read back) if ``torque_off``."""
        with self.bus_lock:
            rest = self._carry_out(self._apply(safety.Exit(torque_off)))
        with contextlib.suppress(MoveRejected):  # logged: nobody to answer
            self._answer(rest)

    def rebooted(self) -> None:
        """The servo was rebooted and configured again: the fault is cleared, disarmed, the
        torque as it reads now."""
        with self.bus_lock:
            try:
                on: bool | None = self.bus.torque_enabled()
            except BusError:
                on = None
            self._apply(safety.Rebooted(on))

    # -- the loop --------------------------------------------------------------------------
    def start(self, torque_on: bool) -> None:
        """Hold the present position (read it, make it the goal, trigger low), then torque on
        (if asked), then run the loop."""
        with self.bus_lock:
            reading, _ = self._read_with_retry(self.bus.setup_attempts)
            try:
                torque: bool | None = self.bus.torque_enabled()
            except BusError:
                torque = None
            position = reading.position - self.settings.zero
            rest = self._carry_out(self._apply(safety.Started(position, torque, arm=torque_on)))
        self._answer(rest)
        self._running = True
        self._thread = threading.Thread(target=self._run, name="hub-control", daemon=True)
        self._thread.start()

    def join(self, timeout: float = 2.0) -> None:
        """End the loop and wait up to ``timeout`` for its thread."""
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self._thread = None

    @property
    def running(self) -> bool:
        """Whether the loop's thread runs."""
        return self._thread is not None and self._thread.is_alive()

    def _read_with_retry(self, attempts: int = 2) -> tuple[HubState, float]:
        """The servo's state and the clock time its request went out, in up to ``attempts``
        reads: the control cycle tries twice (a third would take its next slot); arming and
        starting, off the cycle, try as often as the bus's other set-up transactions (a busy
        PC starved of a few ms can miss two replies in a row). The last failure propagates."""
        for attempt in range(attempts):
            try:
                state = self.bus.receive()
            except BusUnplugged:
                raise
            except BusError:
                if attempt == attempts - 1:
                    raise
                self.stats.read_failures += 1
                continue
            if attempt:
                self.stats.retries_recovered += 1
            return state, self.bus.request_t
        raise AssertionError("unreachable")

    def _run(self) -> None:
        # asked for by the loop's own thread: Linux schedules threads (flm_common.realtime);
        # the node logs it and /diagnostics carries it
        self.scheduling = ask_for_fifo(self.settings.thread_priority)
        clock = self.clock
        # slots are counted, not summed: slot n is due at origin + n * period exactly, so a
        # move of 250 periods is 250 slots whatever the clock's magnitude
        origin = self._origin = clock.monotonic()
        slot = 0
        last_start = None
        while self._running:
            start = clock.monotonic()
            cpu0 = time.thread_time()
            if last_start is not None:
                self.stats.periods.append(start - last_start)
            last_start = start
            if not self._cycle(slot, start - (origin + slot * self.period) > 0.5 * self.period):
                self._running = False
                return
            self.stats.cycles += 1
            self.stats.cycle_cpu.append(time.thread_time() - cpu0)
            slot = self._next_slot(slot, clock.monotonic() - origin)
            # a controlled move's setpoints wait for the next slot too: the servo gets its goals
            # on the grid (waking the cycle for each setpoint put them out unevenly, and an
            # emulated servo, like a real one, follows evenly spaced goals)
            clock.sleep(origin + slot * self.period - clock.monotonic())

    def _cycle(self, slot: int, late: bool) -> bool:
        """One control cycle: the setpoint the safety state gives out, the servo's state read
        back and fed in, the sample. False when the bus is gone."""
        reading = None
        with self.bus_lock:
            rest: list[Action] = []
            setpoint = None
            for action in self._apply(safety.Tick(slot, late)):
                if isinstance(action, safety.Setpoint):
                    setpoint = action
                else:
                    rest.append(action)
            assert setpoint is not None  # every tick puts a setpoint out
            try:
                self.bus.send(self.settings.zero + setpoint.goal, setpoint.trigger)
                # when the packet went to the adapter: what the servo's trigger follows
                sent_t = self.clock.monotonic()
                if self._stream_stamp_ns and self._state.stream is not None:
                    stamp, self._stream_stamp_ns = self._stream_stamp_ns, 0
                    self.stream_latency.append(
                        (self.clock.stamp_ns(sent_t) - stamp) * 1e-9)
                if self.on_setpoint is not None:
                    self.on_setpoint(sent_t, setpoint.goal, setpoint.trigger)
                reading, read_t = self._read_with_retry()
            except BusUnplugged as exc:
                rest += self._carry_out(self._apply(safety.Unplugged(str(exc))))
                self._answer(rest)
                return False
            except BusError as exc:
                rest += self._carry_out(self._apply(safety.ReplyLost(self.clock.monotonic(),
                                                              str(exc))))
            else:
                position = reading.position - self.settings.zero
                error = reading.hardware_error
                rest += self._carry_out(self._apply(safety.Replied(
                    position, error, describe_hardware_error(error) if error else "",
                    self.clock.monotonic())))
        self._answer(rest)
        if reading is not None:
            self._on_sample(Sample(read_t, self._state.position, reading.velocity,
                                   reading.effort, setpoint.reference,
                                   setpoint.reference is not None, setpoint.trigger, sent_t))
        return True

    def _next_slot(self, slot: int, now: float) -> int:
        """The grid slot after ``slot`` that is still worth sending at ``now`` (since the
        grid's origin): the next one, or, more than a period late, the first slot not yet past
        (the missed ones are dropped, not burst, and the grid and a running move's schedule
        stay where they were)."""
        late = now - (slot + 1) * self.period
        missed = math.floor(late / self.period) if late > self.period else 0
        self.stats.dropped_slots += missed
        return slot + 1 + missed

    def on_bus(self, fn: Callable[[], object]) -> object:
        """Run a transaction of the node's (torque, reboot, health) between two cycles."""
        with self.bus_lock:
            return fn()

    def loop_figures(self) -> dict[str, float]:
        """Achieved rate, p99 jitter of the cycle period and CPU per cycle."""
        periods = np.array(self.stats.periods)
        cpu = np.array(self.stats.cycle_cpu)
        if len(periods) < 2:
            return {"rate_hz": 0.0, "jitter_p99_ms": 0.0, "cpu_per_cycle_ms": 0.0}
        return {"rate_hz": 1.0 / float(periods.mean()),
                "jitter_p99_ms": 1e3 * float(np.percentile(np.abs(periods - self.period), 99)),
                "cpu_per_cycle_ms": 1e3 * float(cpu.mean())}
