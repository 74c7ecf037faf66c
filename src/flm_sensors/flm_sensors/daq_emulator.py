"""Emulated acquisition devices on pseudo-terminals, for the tests and ``flm emulate``:

- :class:`DaqEmulator`, a `serial` DAQ streaming one frame per sample (flm_sensors.daq_frame) at
  its rate on its own clock (``clock_ppm`` fast or slow), delivered in bursts as USB does;
- :class:`Ild1402Emulator`, one opto-NCDT 1402 streaming its binary codes.

Both log what they sent and can damage the stream on request: garbage bytes, flipped bits,
truncated or dropped frames, sequence jumps, a stall (timed, or held until released), a
closed port (unplugged).
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from flm_common.pty_port import RawPty
from flm_common.realtime import ask_for_fifo, emulator_priority
from flm_sensors.daq_frame import Frame, encode_frame
from flm_sensors.ild1402 import encode_code

__all__ = ["DEVICE_BUFFER_S", "DaqEmulator", "EmulatorLog", "Ild1402Emulator", "SentFrame",
           "Signals", "StreamFaults"]

#: how long a device waits for a slow reader before its data is lost [s]
DEVICE_BUFFER_S = 1.0
#: (time since start [s]) -> (ADC counts per channel, digital input bits)
Signals = Callable[[float], tuple[tuple[int, ...], int]]


@dataclass
class StreamFaults:
    """Faults to put into the stream: garbage, flipped bits, a truncated frame."""

    garbage_bytes: int = 0  # random bytes before the next frame
    garbage_any: int = 0  # ILD1402: random bytes of any value (high bytes too) before the next
    flip_bits: int = 0  # the next n frames each get one bit flipped
    truncate: int = 0  # the next n frames lose their second half
    drop: int = 0  # the next n frames are not sent (a sequence gap)
    skip_sequence: int = 0  # the sequence number jumps by this much at the next frame
    stall_s: float = 0.0  # send nothing for this long (samples taken meanwhile are lost)
    hold: bool = False  # send nothing until cleared (samples taken meanwhile are lost)


@dataclass
class SentFrame:
    """One frame as sent, when, and whether intact."""

    frame: Frame
    t: float  # time since start of the sample [s]
    intact: bool


@dataclass
class EmulatorLog:
    """What the emulator sent."""

    frames: list[SentFrame] = field(default_factory=list)


class _Streamer:
    """A thread producing samples at ``rate_hz`` on the monotonic clock, delivered in bursts."""

    def __init__(self, rate_hz: float, burst_s: float) -> None:
        #: SCHED_FIFO priority its thread asks for as it starts (0: none; by default
        #: FLM_EMULATOR_PRIORITY's): an emulated device in a load test is the hardware, which
        #: the PC's load does not starve
        self.thread_priority = emulator_priority()
        self.pty = RawPty()
        self.path = self.pty.path
        self.rate_hz = rate_hz
        self.burst_s = burst_s
        self.faults = StreamFaults()
        self.lock = threading.Lock()
        self.rng = random.Random(0)
        self._running = False
        self._thread: threading.Thread | None = None
        self.start_time = 0.0
        self.index = 0  # samples taken so far
        #: (samples written so far, time.monotonic() right after the write)
        self.writes: list[tuple[int, float]] = []
        self.log_writes = True
        self.writes_cut = 0  # writes cut short: nobody was reading the port

    def start(self) -> None:
        self._running = True
        self.start_time = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        ask_for_fifo(self.thread_priority)
        while self._running:
            now = time.monotonic() - self.start_time
            # every sample whose instant has come (index k at k / rate), as a device sends it
            due = int(now * self.rate_hz) + 1
            with self.lock:
                stall = self.faults.stall_s
                self.faults.stall_s = 0.0
                held = self.faults.hold
            if held:
                self.index = due
                time.sleep(self.burst_s)
                continue
            if stall:
                time.sleep(stall)
                self.index = int((time.monotonic() - self.start_time) * self.rate_hz)
                continue
            chunk = bytearray()
            while self.index < due:
                chunk += self._sample(self.index, self.index / self.rate_hz)
                self.index += 1
            if chunk:
                try:
                    if self.pty.offer(bytes(chunk), DEVICE_BUFFER_S) < len(chunk):
                        self.writes_cut += 1
                except OSError:
                    return
                if self.log_writes:
                    self.writes.append((self.index, time.monotonic()))
            time.sleep(self.burst_s)

    def _sample(self, k: int, t: float) -> bytes:
        raise NotImplementedError

    def unplug(self) -> None:
        self._running = False
        self.pty.close()

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.pty.close()

    def __enter__(self) -> _Streamer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class DaqEmulator(_Streamer):
    """The serial DAQ emulated on a pseudo-terminal: frames of the lasers' signals and the trigger
    at the rate, on the device's own clock."""

    def __init__(self, signals: Signals, rate_hz: float = 1000.0, clock_ppm: float = 0.0,
                 burst_s: float = 0.004, start_sequence: int = 0,
                 start_time_us: int = 0, log_frames: bool = True) -> None:
        super().__init__(rate_hz, burst_s)
        self.log_frames = self.log_writes = log_frames  # off for a long-running emulator
        self.signals = signals
        self.clock_ppm = clock_ppm
        self.sequence = start_sequence
        self.start_time_us = start_time_us
        self.log = EmulatorLog()

    def _sample(self, k: int, t: float) -> bytes:
        counts, digital = self.signals(t)
        device_us = self.start_time_us + round(t * (1 + self.clock_ppm * 1e-6) * 1e6)
        with self.lock:
            f = self.faults
            if f.skip_sequence:
                self.sequence += f.skip_sequence
                f.skip_sequence = 0
            frame = Frame(self.sequence & 0xFFFFFFFF, device_us & 0xFFFFFFFF, counts, digital, 0)
            self.sequence += 1
            data = encode_frame(frame)
            intact = True
            prefix = b""
            if f.garbage_bytes:
                prefix = bytes(self.rng.randrange(256) for _ in range(f.garbage_bytes))
                f.garbage_bytes = 0
            if f.drop:
                f.drop -= 1
                data, intact = b"", False
            elif f.flip_bits:
                f.flip_bits -= 1
                i = self.rng.randrange(2, len(data))
                broken = bytearray(data)
                broken[i] ^= 1 << self.rng.randrange(8)
                data, intact = bytes(broken), False
            elif f.truncate:
                f.truncate -= 1
                data, intact = data[:len(data) // 2], False
        if self.log_frames:
            self.log.frames.append(SentFrame(frame, t, intact))
        return prefix + data


class Ild1402Emulator(_Streamer):
    """One laser: ``code_at(t)`` gives the code of the sample taken at ``t`` [s]."""

    def __init__(self, code_at: Callable[[float], int], rate_hz: float = 1000.0,
                 burst_s: float = 0.004) -> None:
        super().__init__(rate_hz, burst_s)
        self.code_at = code_at
        self.sent: list[tuple[float, int, bool]] = []

    def _sample(self, k: int, t: float) -> bytes:
        code = self.code_at(t)
        data = encode_code(code)
        with self.lock:
            f = self.faults
            intact = True
            if f.garbage_bytes:
                # low bytes only: a stray high byte would pair with the next low one
                data = bytes(self.rng.randrange(128) for _ in range(f.garbage_bytes)) + data
                f.garbage_bytes = 0
            if f.garbage_any:
                # stray high bytes too: decoded with the next low byte as made-up codes
                data = bytes(self.rng.randrange(256) for _ in range(f.garbage_any)) + data
                f.garbage_any = 0
            if f.truncate:
                f.truncate -= 1
                data, intact = data[:1], False
        self.sent.append((t, code, intact))
        return data
