"""The daq node's reader loop, without ROS: acquire from the backend, hand each batch to the
core, and when the device is lost close it and reopen it every ``reconnect_period_s`` of the
clock, checking for a stall on every pass. flm_sensors.daq_node runs :meth:`DaqReader.run` in
its reader thread and publishes what it hands over."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from flm_common.clock import Clock
from flm_common.health import ERROR, OK, WARN, Status
from flm_common.realtime import Scheduling, ask_for_fifo
from flm_sensors.backend import Backend, BackendError
from flm_sensors.daq_core import Acquisition, Output
from flm_sensors.daq_settings import DaqSettings

__all__ = ["READ_TIMEOUT_S", "DaqReader", "acquisition_status"]

#: longest one read of the backend waits for data [s]
READ_TIMEOUT_S = 0.02
#: while waiting to reopen a lost device: how long each pass sleeps [s]
IDLE_S = 0.01


class DaqReader:
    """The daq's reader loop, without ROS: the backend read, reopened after a loss, stalls measured
    on the node's clock, the acquisition's output handed to a publisher."""

    def __init__(self, backend: Backend, acquisition: Acquisition, settings: DaqSettings,
                 clock: Clock, on_output: Callable[[Output], None],
                 on_log: Callable[[str, str], None], on_stall: Callable[[], None]) -> None:
        """``on_output``: each batch's ranges and edges; ``on_log(level, text)``: ``info`` or
        ``error`` to log; ``on_stall``: no data for ``stall_s`` (said once per stall)."""
        self.backend = backend
        self.acquisition = acquisition
        self.settings = settings
        self.clock = clock
        self.on_output = on_output
        self.on_log = on_log
        self.on_stall = on_stall
        self.device_open = True
        self.last_error = ""
        #: passes of the loop: each ends with a stall check at the clock's time then
        self.passes = 0
        self._retry_at = 0.0
        #: what the reader's thread runs with, once it started (flm_common.realtime)
        self.scheduling: Scheduling | None = None

    def run(self, running: Callable[[], bool]) -> None:
        """Read until ``running()`` is false, in the calling thread (which first asks for
        the settings' real-time scheduling for itself and logs what it got)."""
        self.scheduling = ask_for_fifo(self.settings.thread_priority)
        self.on_log("info" if self.scheduling.granted else "warning",
                    f"reader: {self.scheduling.text()}")
        while running():
            self.step()

    def step(self) -> None:
        """One pass: reopen a lost device when due, else read once; then check for a stall."""
        self.passes += 1
        if not self.device_open:
            if self.clock.monotonic() < self._retry_at:
                self.clock.sleep(IDLE_S)
                self._check_stall()
                return
            try:
                self.backend.open()
                self.device_open = True
                self.on_log("info", "the device is back")
            except BackendError as exc:
                self.last_error = f"device lost: {exc}; reopening every " \
                                  f"{self.settings.reconnect_period_s:g} s"
                self._retry_at = self.clock.monotonic() + self.settings.reconnect_period_s
                self._check_stall()
                return
        try:
            blocks = self.backend.read(READ_TIMEOUT_S)
        except BackendError as exc:
            self.backend.close()
            self.device_open = False
            self.last_error = f"device lost: {exc}"
            self.on_log("error", self.last_error)
            self._retry_at = self.clock.monotonic() + self.settings.reconnect_period_s
            return
        if blocks:
            out = self.acquisition.process(blocks, self.clock.monotonic())
            for note in out.notes:
                self.on_log("warning", note)
            self.on_output(out)
            if self.last_error.startswith("device lost"):
                self.last_error = ""
        self._check_stall()

    def _check_stall(self) -> None:
        if self.acquisition.check_stall(self.clock.monotonic()):
            self.on_log("error", f"no data for {self.settings.stall_s:g} s")
            self.on_stall()


def acquisition_status(state: str, acquisition: Acquisition, settings: DaqSettings,
                       last_error: str, counters: Mapping[str, int], now: float,
                       problems: Sequence[str] = (),
                       scheduling: Scheduling | None = None) -> Status:
    """What the daq's /diagnostics say: a stall or the last error first, then the lifecycle
    state, then refused real-time scheduling (a warning); every count of the acquisition's and
    the backend's, and the reader's scheduling."""
    health = acquisition.health
    if health.stalled:
        level = ERROR
        message = (f"no data from {', '.join(sorted(health.stalled_sources))} for more than "
                   f"{settings.stall_s:g} s") + (f" ({last_error})" if last_error else "")
    elif last_error:
        level, message = ERROR, last_error
    elif problems:
        level, message = ERROR, "; ".join(problems)
    elif state != "active":
        level, message = WARN, f"lifecycle state {state}"
    elif scheduling is not None and not scheduling.granted:
        level, message = WARN, "acquiring; real-time scheduling refused"
    else:
        level, message = OK, "acquiring"
    values: dict[str, object] = {
        "lifecycle_state": state, "sample_rate_hz": f"{acquisition.rate_hz(now):.1f}",
        "lost_samples": str(health.lost_samples), "stalls": str(health.stalls),
        "trigger_edges": str(health.edges), "bad_status_samples": str(health.bad_status_samples),
        "implausible_samples": str(health.implausible_samples),
        "held_stamps": str(acquisition.held_stamps())}
    for laser in health.samples:
        values[f"{laser}_samples"] = str(health.samples[laser])
        values[f"{laser}_error_samples"] = str(health.laser_errors[laser])
    for key, value in acquisition.clock_figures().items():
        values[key] = f"{value:.3f}"
    values.update({k: str(v) for k, v in counters.items()})
    if scheduling is not None:
        values["scheduling"] = scheduling.text()
    return Status(level, message, values)
