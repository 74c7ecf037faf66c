"""`daq`: the two lasers and the servo's trigger line from the DAQ, as a lifecycle node on the
README's contract.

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
from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.device_node import DeviceNode
from flm_common.diagnostics import ERROR, OK, WARN, publish_guarded, report
from flm_common.message_templates import encode_ranges
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import ParameterError
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.stamps import from_ns
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import Range, TimeReference

from flm_common import contract
from flm_sensors.backend import Backend, BackendError, create_backend
from flm_sensors.daq_core import Acquisition, Output
from flm_sensors.daq_settings import DAQ, daq_settings

READ_TIMEOUT_S = 0.02
TOPICS = {"tip": (contract.TOPIC_LASER_TIP, contract.FRAME_LASER_TIP.name),
          "mid": (contract.TOPIC_LASER_MID, contract.FRAME_LASER_MID.name)}


class DaqNode(DeviceNode):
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
        self.last_error = ""
        self.device_open = False
        self._running = False
        self._thread: threading.Thread | None = None
        #: turns of the reader loop: each ends with a stall check at the clock's time then
        self.reader_passes = 0
        self.range_pubs = {laser: self.create_publisher(Range, spec.name, qos_profile(spec))
                           for laser, (spec, _) in TOPICS.items()}
        self.trigger_pub = self.create_publisher(TimeReference, contract.TOPIC_TRIGGER.name,
                                                 qos_profile(contract.TOPIC_TRIGGER))
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self.create_timer(1.0, self._publish_diagnostics)
        if self.autostart and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    def _host_clock(self) -> float:
        return self.clock.wall_ns() * 1e-9

    # -- lifecycle ---------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.backend = create_backend(self.settings.backend, self.settings, self._host_clock)
            self.backend.open()
        except BackendError as exc:
            self.backend = None
            self.last_error = f"configure: {exc}"
            self.get_logger().error(self.last_error)
            return TransitionCallbackReturn.FAILURE
        self.device_open = True
        self.last_error = ""
        self.acquisition = Acquisition(self.settings)
        self.get_logger().info(f"configured: backend {self.settings.backend} at "
                               f"{self.settings.rate_hz:g} Hz")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="daq-reader", daemon=True)
        self._thread.start()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_reader()
        return super().on_deactivate(state)

    def _stop_reader(self) -> None:
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None

    def release(self) -> None:
        self._stop_reader()
        if self.backend is not None:
            self.backend.close()
        self.backend = None
        self.device_open = False

    # -- the reader thread -------------------------------------------------------------------
    def _reader(self) -> None:
        retry_at = 0.0
        while self._running:
            self.reader_passes += 1
            backend = self.backend
            if backend is None:
                return
            if not self.device_open:
                if self.clock.monotonic() < retry_at:
                    self.clock.sleep(0.01)
                    self._check_stall()
                    continue
                try:
                    backend.open()
                    self.device_open = True
                    self.get_logger().info("the device is back")
                except BackendError as exc:
                    self.last_error = f"device lost: {exc}; reopening every " \
                                      f"{self.settings.reconnect_period_s:g} s"
                    retry_at = self.clock.monotonic() + self.settings.reconnect_period_s
                    self._check_stall()
                    continue
            try:
                blocks = backend.read(READ_TIMEOUT_S)
            except BackendError as exc:
                backend.close()
                self.device_open = False
                self.last_error = f"device lost: {exc}"
                self.get_logger().error(self.last_error)
                retry_at = self.clock.monotonic() + self.settings.reconnect_period_s
                continue
            now = self.clock.monotonic()
            if blocks:
                self._publish(self.acquisition.process(blocks, now))
                if self.last_error.startswith("device lost"):
                    self.last_error = ""
            self._check_stall()

    def _check_stall(self) -> None:
        if self.acquisition.check_stall(self.clock.monotonic()):
            self.get_logger().error(f"no data for {self.settings.stall_s:g} s")
            self._publish_diagnostics()  # at once, not at the next second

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
        state = self.lifecycle_state()
        health = self.acquisition.health
        if health.stalled:
            level = ERROR
            message = f"no data for more than {self.settings.stall_s:g} s" + (
                f" ({self.last_error})" if self.last_error else "")
        elif self.last_error:
            level, message = ERROR, self.last_error
        elif state != "active":
            level, message = WARN, f"lifecycle state {state}"
        else:
            level, message = OK, "acquiring"
        now = self.clock.monotonic()
        values = {"lifecycle_state": state,
                  "sample_rate_hz": f"{self.acquisition.rate_hz(now):.1f}",
                  "lost_samples": str(health.lost_samples),
                  "stalls": str(health.stalls),
                  "trigger_edges": str(health.edges),
                  "bad_status_samples": str(health.bad_status_samples)}
        for laser in health.samples:
            values[f"{laser}_samples"] = str(health.samples[laser])
            values[f"{laser}_error_samples"] = str(health.laser_errors[laser])
        for key, value in self.acquisition.clock_figures().items():
            values[key] = f"{value:.3f}"
        if self.backend is not None:
            values.update({k: str(v) for k, v in self.backend.counters().items()})
        publish_guarded(self, self.diagnostics, report(self, "acquisition", self.settings.backend,
                                                       level, message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(DaqNode, args, usage=parameter_usage("daq", __doc__, DAQ))


if __name__ == "__main__":
    raise SystemExit(main())
