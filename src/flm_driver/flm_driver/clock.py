"""Time as a dependency: the loops that read a clock or sleep take a :class:`Clock`, so that tests
hand them a :class:`SimulatedClock` and assert exact schedules, counts and stamps instead of
racing the host's scheduler. No rclpy."""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """A monotonic clock [s] and a way to wait on it."""

    def monotonic(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class SystemClock:
    """The host's monotonic clock: what the nodes run on."""

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0.0:
            time.sleep(seconds)


#: The one system clock every default refers to.
SYSTEM_CLOCK = SystemClock()


class SimulatedClock:
    """A clock that moves only when told: ``sleep`` advances it at once by the time asked (the
    sleeper owns the time line), ``advance`` injects a stall of the host. Thread-safe; a sleep
    still yields the interpreter for a moment so that other threads (a pseudo-terminal's
    emulator, the test) get to run."""

    def __init__(self, start: float = 1000.0) -> None:
        self._t = float(start)
        self._lock = threading.Lock()

    def monotonic(self) -> float:
        with self._lock:
            return self._t

    def sleep(self, seconds: float) -> None:
        if seconds > 0.0:
            self.advance(seconds)
        time.sleep(0)

    def advance(self, seconds: float) -> None:
        if seconds < 0.0:
            raise ValueError(f"a clock does not go back ({seconds} s)")
        with self._lock:
            self._t += seconds
