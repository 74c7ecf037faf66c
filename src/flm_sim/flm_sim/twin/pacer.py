"""The twin's pacing, without ROS: the physics advanced in chunks ahead of the clock, and each
message handed out when the clock reaches its simulated instant (``speed`` x real time; 0: as
fast as it computes), the scheduled autostart move, and the stop after ``stop_after_s``. The
twin node runs :meth:`TwinPacer.step` in its physics thread and publishes what it hands over.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from flm_common.clock import Clock
from flm_sim.twin.core import CHUNK_STEPS, Chunk, TwinEngine

#: a message to publish at its simulated instant [s]: (instant, topic, message)
Timed = tuple[float, str, Any]

__all__ = ["TwinPacer"]


class TwinPacer:
    """The twin's physics paced against a clock, without ROS: chunks advanced as time passes, their
    messages handed to a publisher."""

    def __init__(self, engine: TwinEngine, clock: Clock, speed: float,
                 messages_of: Callable[[Chunk], Iterable[Timed]], initial: Iterable[Timed],
                 autostart_at: float, stop_after: float,
                 on_autostart: Callable[[], None]) -> None:
        """``messages_of``: a chunk of the run's messages, sorted by instant (the node's
        encoder: flm_sim.twin.messages); ``initial``: what goes out at t = 0;
        ``autostart_at``/``stop_after`` [s of simulated time, < 0: never]; ``on_autostart``:
        called once when the simulated time reaches ``autostart_at``."""
        self.engine = engine
        self.clock = clock
        self.speed = speed
        self.messages_of = messages_of
        self.stop_after = stop_after
        self.autostart_at = autostart_at
        self.on_autostart = on_autostart
        self._autostarted = autostart_at < 0.0
        self.start = clock.monotonic()
        self.queue: deque[Timed] = deque(initial)
        #: how late each message went out against its instant [s of real time]
        self.lags: deque[float] = deque(maxlen=2000)
        self.now_sim = 0.0
        #: how many steps the physics runs ahead of the clock (the node makes it 1 while a
        #: vibration controller may stream, so that its setpoints act at once)
        self.ahead_steps: Callable[[], int] = lambda: CHUNK_STEPS

    def step(self, publish: Callable[[float, str, Any], None]) -> bool:
        """One turn: advance, ``publish(instant, topic, message)`` what is due, sleep to the
        next step's instant. False once ``stop_after`` is reached (its last messages out)."""
        engine, dt = self.engine, self.engine.dt
        if not self._autostarted and engine.time >= self.autostart_at - 1e-9:
            self._autostarted = True
            self.on_autostart()
        if self.speed == 0.0:
            now_sim = engine.time
        else:
            now_sim = (self.clock.monotonic() - self.start) * self.speed
        if 0.0 <= self.stop_after <= now_sim:
            # the physics runs ahead of the clock: what is computed up to the stop goes out
            while self.queue and self.queue[0][0] <= self.stop_after + 1e-9:
                t, topic, msg = self.queue.popleft()
                publish(t, topic, msg)
            return False
        ahead = self.ahead_steps()
        while engine.time < now_sim + ahead * dt:
            chunk = engine.advance(ahead)
            self.queue.extend(self.messages_of(chunk))
            if self.speed == 0.0:
                now_sim = engine.time
                break
        while self.queue and self.queue[0][0] <= now_sim + 1e-9:
            t, topic, msg = self.queue.popleft()
            publish(t, topic, msg)
            if self.speed > 0.0:
                self.lags.append(self.clock.monotonic() - self.start - t / self.speed)
        self.now_sim = now_sim
        if self.speed > 0.0:
            next_due = (math.floor(now_sim / dt + 1e-9) + 1) * dt / self.speed
            self.clock.sleep(self.start + next_due - self.clock.monotonic())
        return True
