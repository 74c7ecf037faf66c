"""Time as a dependency: the loops that read a clock or sleep take a :class:`Clock`, so that tests
hand them a :class:`SimulatedClock` and assert exact schedules, counts and stamps instead of
racing the host's scheduler. No rclpy."""

from __future__ import annotations

import threading
import time
from typing import Protocol

__all__ = ["SYSTEM_CLOCK", "Clock", "SimulatedClock", "SystemClock"]


class Clock(Protocol):
    """A monotonic clock [s], the wall time [ns since the epoch] at the same instant (what
    messages are stamped with), and a way to wait on the clock."""

    def monotonic(self) -> float:
        """Seconds on a monotonic clock."""

    def wall_ns(self) -> int:
        """Wall-clock time [ns since the epoch]."""

    def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` of this clock."""

    def stamp_ns(self, t: float) -> int:
        """The wall time [ns] of the monotonic instant ``t`` (a recent one)."""
        ...


class SystemClock:
    """The host's monotonic clock: what the nodes run on."""

    def monotonic(self) -> float:
        """The host's monotonic clock [s]."""
        return time.monotonic()

    def wall_ns(self) -> int:
        """The host's wall clock [ns since the epoch]."""
        return time.time_ns()

    def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` of real time (nothing for zero or less)."""
        if seconds > 0.0:
            time.sleep(seconds)

    def stamp_ns(self, t: float) -> int:
        # both clocks read together: the wall clock may be slewed, the monotonic one is not
        """The wall-clock stamp [ns] of the monotonic instant ``t``."""
        return time.time_ns() - round((time.monotonic() - t) * 1e9)


#: The one system clock every default refers to.
SYSTEM_CLOCK = SystemClock()


class SimulatedClock:
    """A clock that moves only when told: ``sleep`` advances it at once by the time asked (the
    sleeper owns the time line), ``advance`` injects a stall of the host. Thread-safe; a sleep
    still yields the interpreter for a moment so that other threads (a pseudo-terminal's
    emulator, the test) get to run."""

    def __init__(self, start: float = 1000.0, epoch_ns: int = 1_800_000_000 * 10**9) -> None:
        """``epoch_ns``: the wall time at monotonic 0."""
        self._t = float(start)
        self._epoch_ns = epoch_ns
        self._lock = threading.Lock()

    def monotonic(self) -> float:
        """The simulated monotonic time [s]."""
        with self._lock:
            return self._t

    def wall_ns(self) -> int:
        """The simulated wall clock: the epoch plus the monotonic time [ns]."""
        return self._epoch_ns + round(self.monotonic() * 1e9)

    def stamp_ns(self, t: float) -> int:
        """The simulated wall-clock stamp [ns] of the monotonic instant ``t``."""
        return self._epoch_ns + round(t * 1e9)

    def sleep(self, seconds: float) -> None:
        """Advance the clock by ``seconds`` (what a simulated sleep does)."""
        if seconds > 0.0:
            self.advance(seconds)
        time.sleep(0)

    def advance(self, seconds: float) -> None:
        """Move the clock ``seconds`` on (ValueError if negative)."""
        if seconds < 0.0:
            raise ValueError(f"a clock does not go back ({seconds} s)")
        with self._lock:
            self._t += seconds
