"""The emulated devices' threads (the servo's on its pseudo-terminal, the DAQ's) at the
SCHED_FIFO priority they are given, as the kernel reports it for each thread
(sched_getscheduler(2)): make test's load tests run the hardware at 60 (FLM_EMULATOR_PRIORITY,
conftest.py)."""

from __future__ import annotations

import os
import time

import pytest

from flm_driver.servo_emulator import EmulatedServo, ServoPty
from flm_sensors.daq_emulator import DaqEmulator


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root or an rtprio limit")
def test_an_emulated_servo_and_daq_serve_at_the_priority_asked():
    pty = ServoPty([EmulatedServo()], thread_priority=21)
    daq = DaqEmulator(lambda t: ((0, 0), 0))
    daq.thread_priority = 22
    daq.start()
    try:
        for thread, priority in ((pty._thread, 21), (daq._thread, 22)):
            deadline = time.monotonic() + 30.0
            while os.sched_getparam(thread.native_id).sched_priority != priority:
                assert time.monotonic() < deadline, thread.name
                time.sleep(0.01)
            assert os.sched_getscheduler(thread.native_id) == os.SCHED_FIFO
    finally:
        daq.close()
        pty.close()


def test_by_default_they_take_the_suites_priority():
    """conftest.py sets FLM_EMULATOR_PRIORITY=60 for the run (unless it was set already)."""
    expected = int(os.environ["FLM_EMULATOR_PRIORITY"])
    pty = ServoPty([EmulatedServo()])
    daq = DaqEmulator(lambda t: ((0, 0), 0))
    try:
        assert pty.thread_priority == expected and daq.thread_priority == expected
    finally:
        daq.close()
        pty.close()
