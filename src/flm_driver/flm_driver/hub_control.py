"""hub_driver's control loop: the 3-4-5 setpoints streamed at the control rate from one thread
on a monotonic clock, the trigger raised with the first setpoint and lowered with the last, the
servo's state read back every cycle, and the fault reactions. No rclpy: the node maps samples to
topics and commands to calls.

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
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import (
    HubMove,
    MoveLimits,
    MoveRejected,
    require_enabled,
    validate_move,
)
from flm_common.realtime import Scheduling, ask_for_fifo
from flm_driver.hub_bus import BusError, BusUnplugged, HubBus, HubState, describe_hardware_error

__all__ = ["ControlSettings", "HubController", "LoopStats", "Sample"]


@dataclass(frozen=True)
class ControlSettings:
    rate_hz: float = 250.0
    #: the servo angle [rad] that is the hub's zero: hub angle = servo angle - zero
    zero: float = 0.0
    max_consecutive_failures: int = 3
    #: ... and the silence must have lasted this long [s] on the loop's clock: a busy PC misses
    #: a few replies in a row (each read a few ms), a lost servo stays silent
    min_silence_s: float = 0.05
    #: SCHED_FIFO priority the loop's thread asks for as it starts (0: none; flm_common.realtime)
    thread_priority: int = 0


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
    cycles: int = 0
    read_failures: int = 0  # sync reads without a valid reply (each retried once)
    retries_recovered: int = 0
    aborted_moves: int = 0
    dropped_slots: int = 0  # grid slots skipped because a cycle came more than a period late

    def __post_init__(self) -> None:
        self.periods: deque[float] = deque(maxlen=5000)
        self.cycle_cpu: deque[float] = deque(maxlen=5000)


class HubController:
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
        self._on_sample = on_sample
        self._on_event = on_event
        self._lock = threading.Lock()
        # the SDK's port is not thread-safe: every transaction, the loop's and the node's, holds it
        self.bus_lock = threading.Lock()
        self._move: HubMove | None = None
        #: the grid slot of the running move's first setpoint (None: not started yet)
        self._move_slot: int | None = None
        self._abort = False
        self.hold = 0.0  # hub angle held while idle
        self._last_goal = 0.0  # the last setpoint sent
        self.position = 0.0  # last hub angle read
        self.enabled = False  # armed: torque on and moves accepted
        #: Torque Enable as the servo last reported or took it (None: unknown, it does not
        #: answer); /diagnostics says this, not what the driver meant
        self.torque_on: bool | None = None
        self._torque_off_pending = False  # after a loss: turn torque off once it answers
        self.fault: str | None = None
        self.stats = LoopStats()
        #: called with (send time, hub angle, trigger) of each setpoint as it goes out, when
        #: set (tests: what the loop sent); None in the node, which keeps nothing per cycle
        self.on_setpoint: Callable[[float, float, bool], None] | None = None
        self._running = False
        self._thread: threading.Thread | None = None

    # -- commands (any thread) ---------------------------------------------------------------
    @property
    def moving(self) -> bool:
        return self._move is not None

    def command_move(self, target: float, duration: float,
                     shaper: ShaperSpec | None = None) -> HubMove:
        """Validate (flm_common.move_validation) and start a move from the held angle at the
        next cycle. Raises MoveRejected with the caller's message."""
        with self._lock:
            if self.fault is not None:
                raise MoveRejected(f"rejected: the driver is in fault ({self.fault}); call "
                                   "hub/reboot")
            require_enabled(self.enabled)
            move = validate_move(self.hold, target, duration, self.limits, self.moving, shaper)
            self._move = move
            self._move_slot = None  # set by the loop at the first setpoint
            return move

    def stop(self) -> bool:
        """Abort a running move at the next cycle and hold where the hub is. True if one ran."""
        with self._lock:
            if self._move is None:
                return False
            self._abort = True
            return True

    # -- the loop ----------------------------------------------------------------------------
    def start(self, torque_on: bool) -> None:
        """Hold the present position (read it, make it the goal, trigger low), then torque on
        (if asked), then run the loop."""
        with self.bus_lock:
            state, _ = self._read_with_retry(self.bus.setup_attempts)
            self.hold = self.position = state.position - self.settings.zero
            self.bus.send(self.settings.zero + self.hold, False)
            if torque_on:
                self.bus.set_torque(True)
            try:
                self.torque_on = self.bus.torque_enabled()
            except BusError:
                self.torque_on = None
        self.enabled = torque_on
        self._abort = False
        self._move = None
        self._running = True
        self._thread = threading.Thread(target=self._run, name="hub-control", daemon=True)
        self._thread.start()

    def join(self, timeout: float = 2.0) -> None:
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self._thread = None

    @property
    def running(self) -> bool:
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

    def _latch(self, text: str) -> None:
        with self._lock:
            if self._move is not None:
                self.stats.aborted_moves += 1
            self._move = None
            self._abort = False
            self.fault = text
            self.hold = self.position
            self.enabled = False  # any fault disarms: hub/reboot, then hub/enable
        self._on_event("error", text)

    def _torque_off_read_back(self) -> bool | None:
        """Turn torque off and read Torque Enable back (with the bus's lock held): what the
        servo says, or None when it does not answer."""
        # a latched error may refuse the write: the read says where it stands
        with contextlib.suppress(BusError):
            self.bus.set_torque(False)
        try:
            self.torque_on = self.bus.torque_enabled()
        except BusError:
            self.torque_on = None
        return self.torque_on

    def _run(self) -> None:
        # asked for by the loop's own thread: Linux schedules threads (flm_common.realtime);
        # the node logs it and /diagnostics carries it
        self.scheduling = ask_for_fifo(self.settings.thread_priority)
        clock = self.clock
        # slots are counted, not summed: slot n is due at origin + n * period exactly, so a
        # move of 250 periods is 250 slots whatever the clock's magnitude
        origin = clock.monotonic()
        slot = 0
        last_start = None
        failures = 0
        silent_since = 0.0  # when the present run of failed cycles began
        zero = self.settings.zero
        while self._running:
            due = origin + slot * self.period  # this cycle's scheduled time
            start = clock.monotonic()
            cpu0 = time.thread_time()
            if last_start is not None:
                self.stats.periods.append(start - last_start)
            last_start = start
            with self._lock:
                move = self._move
                if move is not None and self._abort:
                    self.stats.aborted_moves += 1
                    self._move = move = None
                    self._abort = False
                    # the move's last setpoint, where the hub is within a cycle: the goal stops
                    # there rather than stepping back to the last (older) reading, which a
                    # loaded host may leave more than a cycle behind
                    self.hold = self._last_goal
                    self._on_event("warning", "move aborted by hub/stop")
                if move is not None and self._move_slot is None:
                    if start - due > 0.5 * self.period:
                        move = None  # a late cycle: the move starts on the next slot, on time
                    else:
                        self._move_slot = slot
                first_slot = self._move_slot
            reference = None
            trigger = False
            goal = self.hold
            if move is not None and first_slot is not None:
                # the curve sampled on the cycle's schedule, not at its (jittery) wake-up: the
                # servo gets evenly spaced samples of the 3-4-5 curve
                elapsed = (slot - first_slot) * self.period
                reference = move.at(elapsed)
                goal = reference[0]
                # the last setpoint (t >= T, to the grid's rounding) lowers the trigger
                trigger = elapsed < move.duration - 1e-9
            try:
                with self.bus_lock:
                    if move is None:
                        goal = self.hold  # under the bus's lock: arm() may just have moved it
                    self.bus.send(zero + goal, trigger)
                    # when the packet went to the adapter: what the servo's trigger follows
                    sent_t = clock.monotonic()
                    if self.on_setpoint is not None:
                        self.on_setpoint(sent_t, goal, trigger)
                    self._last_goal = goal
                    state, read_t = self._read_with_retry()
                failures = 0
            except BusUnplugged as exc:
                self._latch(f"the bus failed: {exc}")
                self._running = False
                return
            except BusError as exc:
                failures += 1
                if failures == 1:
                    silent_since = start
                if failures >= self.settings.max_consecutive_failures and \
                        clock.monotonic() - silent_since >= self.settings.min_silence_s:
                    self._latch(f"{failures} control cycles in a row without a reply ({exc}); "
                                "move aborted, holding position; torque: unknown until the "
                                "servo answers")
                    self._send_quietly(zero + self.hold)
                    self.torque_on = None
                    self._torque_off_pending = True
                    failures = 0
                state = None
            if state is not None and self._torque_off_pending:
                # the servo answers again after a loss: what a fault means, torque off
                self._torque_off_pending = False
                with self.bus_lock:
                    on = self._torque_off_read_back()
                if on is False:
                    self._on_event("warning", "the servo answers again: torque turned off "
                                           "(read back)")
                else:
                    self._on_event("error", "the servo answers again but its torque could not "
                                            "be turned off (Torque Enable reads "
                                            f"{'on' if on else 'nothing'}): power it off")
            if state is not None:
                self.position = state.position - zero
                if not self.enabled and move is None:
                    # disarmed: the goal follows the hub, so that arming never makes it jump
                    self.hold = self.position
                if state.hardware_error and self.fault is None:
                    # a fault disarms: torque off, whether or not the error is one the servo
                    # shuts down for; then say what the servo reports
                    with self.bus_lock:
                        on = self._torque_off_read_back()
                    torque = {False: "torque off", True: "torque still ON (the servo refused "
                              "to turn it off)", None: "torque unknown (no reply)"}[on]
                    self._latch(f"{describe_hardware_error(state.hardware_error)}: {torque} "
                                "(read back); call hub/reboot")
                    self.enabled = False
                    self._send_quietly(zero + self.position)
                moving = move is not None
                if move is not None and reference is not None and not trigger:
                    with self._lock:
                        if self._move is move:
                            self._move = None
                            self.hold = move.target
                self._on_sample(Sample(read_t, self.position, state.velocity, state.effort,
                                       reference, moving, trigger, sent_t))
            self.stats.cycles += 1
            self.stats.cycle_cpu.append(time.thread_time() - cpu0)
            slot = self._next_slot(slot, clock.monotonic() - origin)
            clock.sleep(origin + slot * self.period - clock.monotonic())

    def _next_slot(self, slot: int, now: float) -> int:
        """The grid slot after ``slot`` that is still worth sending at ``now`` (since the
        grid's origin): the next one, or, more than a period late, the first slot not yet past
        (the missed ones are dropped, not burst, and the grid and a running move's schedule
        stay where they were)."""
        late = now - (slot + 1) * self.period
        missed = math.floor(late / self.period) if late > self.period else 0
        self.stats.dropped_slots += missed
        return slot + 1 + missed

    def _send_quietly(self, goal: float) -> None:
        """Hold ``goal`` with the trigger low, if the bus still answers."""
        try:
            with self.bus_lock:
                self.bus.send(goal, False)
        except BusError:
            pass

    def arm(self, on: bool) -> None:
        """Arm: hold where the hub is, then torque on, and accept moves; disarm: torque off
        (stop a move first). Between two cycles of the loop."""
        with self.bus_lock:
            if on:
                state, _ = self._read_with_retry(self.bus.setup_attempts)
                self.hold = self.position = state.position - self.settings.zero
                self.bus.send(self.settings.zero + self.hold, False)
            self.bus.set_torque(on)
            self.enabled = self.torque_on = on

    def on_bus(self, fn: Callable[[], object]) -> object:
        """Run a transaction of the node's (torque, reboot, health) between two cycles."""
        with self.bus_lock:
            return fn()

    def clear_fault(self) -> None:
        with self._lock:
            self.fault = None
            self.hold = self.position

    def loop_figures(self) -> dict[str, float]:
        """Achieved rate, p99 jitter of the cycle period and CPU per cycle."""
        periods = np.array(self.stats.periods)
        cpu = np.array(self.stats.cycle_cpu)
        if len(periods) < 2:
            return {"rate_hz": 0.0, "jitter_p99_ms": 0.0, "cpu_per_cycle_ms": 0.0}
        return {"rate_hz": 1.0 / float(periods.mean()),
                "jitter_p99_ms": 1e3 * float(np.percentile(np.abs(periods - self.period), 99)),
                "cpu_per_cycle_ms": 1e3 * float(cpu.mean())}
