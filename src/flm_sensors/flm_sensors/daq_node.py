"""`daq`: the two lasers and the servo's trigger line from the DAQ, as a lifecycle node on the
contract (docs/contract.md).

The node maps parameters (flm_sensors.daq_settings) onto a backend (flm_sensors.backend_*) and
the core (flm_sensors.daq_core), and the core's output onto topics. Configure opens the device
(a missing one or a missing driver fails with its reason); activate starts the reader thread,
which acquires, stamps and publishes every sample (never an rclpy timer); deactivate stops it;
cleanup and shutdown close the device. A lost device is reopened every
``reconnect_period_s`` while active. With ``autostart`` (default) it configures and activates
itself.
"""

from __future__ import annotations

import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import Range, TimeReference

from flm_common import contract
from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.device_node import DeviceNode
from flm_common.diagnostics import publish_guarded, publish_status
from flm_common.message_templates import encode_ranges
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import ParameterError
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.stamps import from_ns
from flm_sensors.backend import Backend, BackendError, create_backend
from flm_sensors.daq_core import Acquisition, Output
from flm_sensors.daq_reader import DaqReader, acquisition_status
from flm_sensors.daq_settings import DAQ, daq_settings

__all__ = ["DaqNode", "main"]

TOPICS = {"tip": (contract.TOPIC_LASER_TIP, contract.FRAME_LASER_TIP.name),
          "mid": (contract.TOPIC_LASER_MID, contract.FRAME_LASER_MID.name)}


class DaqNode(DeviceNode):
    """The ``daq`` lifecycle node: a backend read in a reader thread, the lasers' ranges and the
    trigger published, /diagnostics."""

    def __init__(self, clock: Clock = SYSTEM_CLOCK, **kwargs: Any) -> None:
        """``clock``: the host's clocks, the wall one samples are stamped on and the monotonic
        one of stall detection and reconnects (tests pass a simulated one); ``kwargs`` go to
        rclpy's LifecycleNode (tests pass ``parameter_overrides``)."""
        super().__init__("daq", **kwargs)
        self.clock = clock
        values = declare_parameters(self, DAQ)
        try:
            self.settings = daq_settings(values)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        self.autostart = bool(values["autostart"])
        self.backend: Backend | None = None
        self.acquisition = Acquisition(self.settings)
        self.reader: DaqReader | None = None
        self._configure_error = ""
        self._running = False
        self._thread: threading.Thread | None = None
        # /diagnostics reports an unconfigured node too: an ordinary publisher
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self.create_timer(1.0, self._on_second)
        #: with autostart, a device that could not be opened (absent, busy) is tried again
        #: every reconnect_period_s, as after a loss
        self._start_again_at: float | None = None
        if self.autostart:
            self._start()

    def _start(self) -> None:
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self._start_again_at = None
            self.trigger_activate()
        else:
            self._start_again_at = self.clock.monotonic() + self.settings.reconnect_period_s

    def _on_second(self) -> None:
        if self._start_again_at is not None and self.lifecycle_state() == "unconfigured" and \
                self.clock.monotonic() >= self._start_again_at:
            self._start()
        self._publish_diagnostics()

    @property
    def last_error(self) -> str:
        """The last error of the reader or of the node."""
        reader_error = self.reader.last_error if self.reader is not None else ""
        return reader_error or self._configure_error

    @property
    def reader_passes(self) -> int:
        """turns of the reader loop: each ends with a stall check at the clock's time then"""
        return self.reader.passes if self.reader is not None else 0

    def _host_clock(self) -> float:
        return self.clock.wall_ns() * 1e-9

    # -- lifecycle: DeviceNode's hooks -------------------------------------------------------
    def configure_device(self) -> bool:
        """Make the lifecycle publishers and the reader."""
        self.range_pubs = {laser: self.data_publisher(Range, spec.name, qos_profile(spec))
                           for laser, (spec, _) in TOPICS.items()}
        self.trigger_pub = self.data_publisher(TimeReference, contract.TOPIC_TRIGGER.name,
                                               qos_profile(contract.TOPIC_TRIGGER))
        try:
            backend = create_backend(self.settings.backend, self.settings, self._host_clock)
            backend.open()
        except BackendError as exc:
            self._configure_error = f"configure: {exc}"
            self.get_logger().error(self._configure_error)
            return False
        self.backend = backend
        self._configure_error = ""
        self.acquisition = Acquisition(self.settings)
        self.reader = DaqReader(backend, self.acquisition, self.settings, self.clock,
                                self._publish, self._log, self._publish_diagnostics)
        self.get_logger().info(f"configured: backend {self.settings.backend} at "
                               f"{self.settings.rate_hz:g} Hz")
        return True

    def activate_device(self) -> bool:
        """Start the reader thread."""
        reader = self.reader
        assert reader is not None  # configured before activated
        self._running = True
        self._thread = threading.Thread(target=reader.run, args=(lambda: self._running,),
                                        name="daq-reader", daemon=True)
        self._thread.start()
        return True

    def deactivate_device(self) -> None:
        """Stop the reader thread."""
        self._stop_reader()

    def _stop_reader(self) -> None:
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None

    def release(self) -> None:
        """Stop the reader and close the device."""
        self._stop_reader()
        if self.backend is not None:
            self.backend.close()
        self.backend = None
        self.reader = None

    # -- what the reader hands over ----------------------------------------------------------
    def _log(self, level: str, text: str) -> None:
        if level == "error":  # one call site per severity (rclpy insists)
            self.get_logger().error(text)
        elif level == "warning":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish(self, out: Output) -> None:
        for laser, (stamps, ranges) in out.ranges.items():
            publish_guarded(self, self.range_pubs[laser],
                            *encode_ranges(stamps, TOPICS[laser][1], ranges))
        edges = []
        for stamp_ns, rising in out.edges:
            msg = TimeReference()
            msg.header.stamp.sec, msg.header.stamp.nanosec = from_ns(stamp_ns)
            msg.time_ref = msg.header.stamp
            msg.source = contract.TRIGGER_RISING if rising else contract.TRIGGER_FALLING
            edges.append(msg)
        publish_guarded(self, self.trigger_pub, *edges)

    # -- health ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        if not self.context.ok():
            return
        backend = self.backend
        counters = backend.counters() if backend is not None else {}
        problems = backend.problems() if backend is not None else []
        publish_status(self, self.diagnostics, "acquisition", self.settings.backend,
                       acquisition_status(self.lifecycle_state(), self.acquisition,
                                          self.settings, self.last_error, counters,
                                          self.clock.monotonic(), problems,
                                          self.reader.scheduling if self.reader else None))


def main(args: list[str] | None = None) -> int:
    """Run the daq node; the exit status."""
    return run_node(DaqNode, args, usage=parameter_usage("daq", __doc__, DAQ))


if __name__ == "__main__":
    raise SystemExit(main())
