"""The laser fault drill (docs/daq.md's fault table) through the real client library: two ILD1402s
emulated on pseudo-terminals (flm_sensors.daq_emulator), read by the ild1402 backend with pyserial
and stamped by the daq core, while the tip laser pauses for 0.5 s, sends bursts of random bytes,
loses bytes, and is unplugged for 2 s and plugged in again. Each sample's true time is known from
its code (the emulator counts time in it), so each stamp is held to it."""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flm_common.realtime import ask_for_fifo
from flm_sensors.backend import create_backend
from flm_sensors.daq_core import Acquisition
from flm_sensors.daq_emulator import Ild1402Emulator
from flm_sensors.daq_settings import daq_settings
from flm_sensors.ild1402 import Ild1402Range

#: each laser's stamps, held to its true sample time in real time: make test runs
#: the `alone` tests one at a time, beside the suite's other workers, the devices and the reader
#: at SCHED_FIFO (a loaded host's scheduling is not the stamping's to measure)
pytestmark = pytest.mark.alone

RANGE = Ild1402Range()
#: the lasers' threads (the hardware) and the daq's reader (its documented thread_priority)
DEVICE_PRIORITY = 60
READER_PRIORITY = 50
CODES = 15000  # codes count milliseconds, from 300 up: one step is 6 um, a plausible change


class TimedLaser:
    """An emulated laser whose code says when its sample was taken (ms since ``t0``)."""

    def __init__(self, t0: float) -> None:
        self.t0 = t0
        self.emulator = Ild1402Emulator(self.code_at)

    def code_at(self, t: float) -> int:
        return 300 + round((self.emulator.start_time + t - self.t0) * 1000) % CODES

    def true_time(self, range_m: np.ndarray) -> np.ndarray:
        """The monotonic time each range was taken, from its code (within a CODES ms run)."""
        codes = np.array([RANGE.code_of(r) if math.isfinite(r) else -1 for r in range_m])
        return np.where(codes >= 0, self.t0 + (codes - 300) * 1e-3, np.nan)


def relink(link: Path, target: str) -> None:
    tmp = link.with_suffix(".new")
    tmp.symlink_to(target)
    os.replace(tmp, link)


@pytest.mark.slow
@pytest.mark.fault_drill
def test_each_lasers_stamps_stay_true_through_pause_garbage_loss_and_replug(tmp_path):
    t0 = time.monotonic()
    tip, mid = TimedLaser(t0), TimedLaser(t0)
    link = tmp_path / "tip"
    link.symlink_to(tip.emulator.path)
    settings = daq_settings({"backend": "ild1402", "tip.port": str(link),
                             "mid.port": mid.emulator.path, "serial.port": "", "lag_s": 0.0,
                             "reconnect_period_s": 0.2})
    backend = create_backend("ild1402", settings, time.monotonic)
    acq = Acquisition(settings)
    got: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"tip": [], "mid": []}
    problems: list[str] = []
    running = True

    def read() -> None:
        # the daq's reader at its documented thread_priority (docs/realtime.md), as on a lab
        # PC given rtprio: the PC's load (the suite's other workers) starves neither it nor
        # the devices (the emulators at 60)
        ask_for_fifo(READER_PRIORITY)
        while running:
            blocks = backend.read(0.02)
            if blocks:
                out = acq.process(blocks, time.monotonic())
                for laser, (stamps, ranges) in out.ranges.items():
                    got[laser].append((stamps, ranges))
            problems.extend(backend.problems())

    for laser in (tip, mid):
        laser.emulator.thread_priority = DEVICE_PRIORITY
        laser.emulator.start()
    backend.open()
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    second = TimedLaser(t0)
    try:
        time.sleep(1.5)
        with tip.emulator.lock:
            tip.emulator.faults.stall_s = 0.5  # a pause: what it takes meanwhile is lost
        time.sleep(1.3)
        # when the bursts really went out (a loaded host starts them late): their window
        garbage_from = time.monotonic() - t0
        for _ in range(10):  # bursts of random bytes
            with tip.emulator.lock:
                tip.emulator.faults.garbage_any = 16
            time.sleep(0.05)
        garbage_to = time.monotonic() - t0
        time.sleep(0.3)
        with tip.emulator.lock:
            tip.emulator.faults.truncate = 5  # 5 low bytes lost
        time.sleep(0.8)
        tip.emulator.unplug()
        time.sleep(2.0)  # the 2 s
        second.emulator.thread_priority = DEVICE_PRIORITY
        second.emulator.start()
        relink(link, second.emulator.path)
        time.sleep(1.5)
    finally:
        running = False
        reader.join(timeout=5)
        backend.close()
        mid.emulator.close()
        second.emulator.close()
    stamps = {laser: np.concatenate([s for s, _ in parts]) * 1e-9 for laser, parts in got.items()}
    ranges = {laser: np.concatenate([r for _, r in parts]) for laser, parts in got.items()}
    # every stream's stamps only increase
    for laser in ("tip", "mid"):
        assert np.all(np.diff(stamps[laser]) > 0), laser
    # the healthy laser never stopped while the other failed
    assert np.max(np.diff(stamps["mid"])) < 0.1
    # each tip stamp within 10 ms of its sample's true time, through everything
    truth = np.concatenate([tip.true_time(ranges["tip"][stamps["tip"] < second.emulator.start_time
                                                       - 0.05]),
                            second.true_time(ranges["tip"][stamps["tip"] >=
                                                           second.emulator.start_time - 0.05])])
    ok = np.isfinite(truth)
    error = stamps["tip"][ok] - truth[ok]
    # a garbage code that passes as plausible has no true time: outside the bursts, every one
    at = stamps["tip"][ok] - t0
    # after the mapping's first settling, outside the bursts (and the 0.25 s of timing after)
    clean = (at > 0.5) & ((at < garbage_from - 0.1) | (at > garbage_to + 0.35))
    off = np.abs(error[clean])
    # within the stated bound (the lost samples, 5 ms here) everywhere, and off by more than
    # 2.5 ms only while the byte loss is found (one 0.25 s window of the timing)
    assert np.median(off) < 0.001 and np.max(off) < 0.006, np.percentile(off, [50, 99, 100])
    assert np.count_nonzero(off > 0.0025) < 600, np.count_nonzero(off > 0.0025)
    # what happened is counted, and the lost laser was said
    events = acq.timing["tip"].events
    assert events.gaps >= 1 and events.restarts >= 1
    assert acq.health.implausible_samples > 0
    assert np.all(np.isnan(ranges["tip"]) | ((ranges["tip"] > 0.05) & (ranges["tip"] < 0.15)))
    assert any("tip laser lost" in p for p in problems)
    assert backend.counters()["tip_reopens"] >= 1
