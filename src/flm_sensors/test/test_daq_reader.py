"""The daq's reader loop without DDS (flm_sensors.daq_reader) on a simulated clock: data goes to
the core and out, a lost device is closed and reopened every ``reconnect_period_s`` of the
clock (not sooner, not never), a silent device is a stall said once, and the status names each."""

from __future__ import annotations

import numpy as np

from flm_common.clock import SimulatedClock
from flm_common.health import ERROR, OK, WARN
from flm_sensors.backend import Backend, BackendUnplugged, SampleBlock
from flm_sensors.daq_core import Acquisition, Output
from flm_sensors.daq_reader import DaqReader, acquisition_status
from flm_sensors.daq_settings import daq_settings


class ScriptedBackend(Backend):
    """Each read pops the next item: a block count to deliver, or an exception to raise; open
    fails while ``refuse_open`` > 0."""

    def __init__(self, script: list[int | Exception], clock: SimulatedClock) -> None:
        self.script = script
        self.clock = clock
        self.k = 0
        self.opens = 0
        self.closes = 0
        self.refuse_open = 0

    def open(self) -> None:
        self.opens += 1
        if self.refuse_open > 0:
            self.refuse_open -= 1
            raise BackendUnplugged("no such device")

    def read(self, timeout: float) -> list[SampleBlock]:
        item = self.script.pop(0) if self.script else 0
        if isinstance(item, Exception):
            raise item
        self.clock.sleep(timeout)
        if item == 0:
            return []
        n, k0 = item, self.k
        self.k += n
        ranges = 0.1 + np.zeros(n)
        return [SampleBlock("daq", k0 * 1e-3, 1e-3, self.clock.monotonic(),
                            {"tip": ranges, "mid": ranges.copy()}, np.zeros(n, np.uint8),
                            np.zeros(n, np.uint8))]

    def close(self) -> None:
        self.closes += 1


def reader_on(script: list[int | Exception]) -> tuple[DaqReader, ScriptedBackend, list]:
    clock = SimulatedClock()
    settings = daq_settings({"reconnect_period_s": 1.0, "stall_s": 0.5})
    backend = ScriptedBackend(script, clock)
    said: list[tuple[str, str]] = []
    outputs: list[Output] = []
    reader = DaqReader(backend, Acquisition(settings), settings, clock, outputs.append,
                       lambda level, text: said.append((level, text)),
                       lambda: said.append(("stall", "")))
    return reader, backend, [said, outputs]


def test_data_goes_out_and_the_status_is_ok_while_active() -> None:
    reader, _, (said, outputs) = reader_on([10, 10])
    reader.step()
    reader.step()
    assert sum(len(o.ranges["tip"][0]) for o in outputs) == 20 and not said
    status = acquisition_status("active", reader.acquisition, reader.settings, reader.last_error,
                                {}, reader.clock.monotonic())
    assert status.level == OK and status.values["tip_samples"] == "20"
    assert acquisition_status("inactive", reader.acquisition, reader.settings, "", {},
                              reader.clock.monotonic()).level == WARN


def test_a_lost_device_is_reopened_every_reconnect_period_of_the_clock() -> None:
    reader, backend, (said, _) = reader_on([10, BackendUnplugged("EIO"), 10])
    backend.refuse_open = 1
    reader.step()
    reader.step()  # the read fails: closed, an error said
    assert backend.closes == 1 and said[-1][0] == "error" and "device lost" in reader.last_error
    lost_at = reader.clock.monotonic()
    while backend.opens == 0:
        reader.step()
    # not reopened before the period was up, then refused once: the next try a period later
    assert reader.clock.monotonic() - lost_at >= 1.0
    assert "reopening every 1 s" in reader.last_error
    refused_at = reader.clock.monotonic()
    while backend.opens == 1:
        reader.step()
    assert reader.clock.monotonic() - refused_at >= 1.0
    assert ("info", "the device is back") in said
    reader.step()  # data again: the loss is over
    assert reader.last_error == ""


def test_a_silent_device_is_one_stall() -> None:
    reader, _, (said, _) = reader_on([10] + [0] * 100)
    for _ in range(101):
        reader.step()
    assert said.count(("stall", "")) == 1
    status = acquisition_status("active", reader.acquisition, reader.settings, "", {},
                                reader.clock.monotonic())
    assert status.level == ERROR and "no data from daq for more than 0.5 s" in status.message


def test_run_puts_its_own_thread_at_the_settings_sched_fifo_and_the_status_says_so() -> None:
    """thread_priority (flm_common.realtime): the thread running the reader asks for itself, as
    the kernel then reports for that thread; a refusal is a warning in the status."""
    import os
    import threading

    from flm_common.realtime import Scheduling

    clock = SimulatedClock()
    settings = daq_settings({"thread_priority": 10 if os.geteuid() == 0 else 0})
    said: list[tuple[str, str]] = []
    reader = DaqReader(ScriptedBackend([1], clock), Acquisition(settings), settings, clock,
                       lambda out: None, lambda level, text: said.append((level, text)),
                       lambda: None)
    policy = []

    def running() -> bool:
        policy.append(os.sched_getscheduler(threading.get_native_id()))
        return len(policy) < 3

    thread = threading.Thread(target=reader.run, args=(running,))
    thread.start()
    thread.join()
    assert reader.scheduling is not None
    if os.geteuid() == 0:
        assert set(policy) == {os.SCHED_FIFO}
        assert said[0] == ("info", "reader: SCHED_FIFO priority 10")
    status = acquisition_status("active", reader.acquisition, settings, "", {}, clock.monotonic(),
                                scheduling=reader.scheduling)
    assert status.level == OK and status.values["scheduling"] == reader.scheduling.text()
    refused = Scheduling(50, "SCHED_OTHER", 0, "Operation not permitted")
    status = acquisition_status("active", reader.acquisition, settings, "", {}, clock.monotonic(),
                                scheduling=refused)
    assert status.level == WARN and "real-time scheduling refused" in status.message
    assert "rtprio" in status.values["scheduling"]
