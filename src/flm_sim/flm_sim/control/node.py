"""`vibration_controller`: closed-loop vibration control from the lasers, a lifecycle node.

It loads the gains `flm control design` wrote (a parameter file), and during each controlled
move (hub_driver's or the twin's ``stream.enabled``) it runs the LQG step once per DAQ sample
pair, at most at its control rate (500 Hz), and streams the corrected setpoints on
hub/setpoint_stream. The work is flm_sim.control.runner's (pure); this node maps messages onto
it. The step runs in the laser callbacks (an EventsExecutor with raw messages, never a timer at
the control rate), so a setpoint goes out as soon as its laser sample is in. Lifecycle:
configure loads and checks the gains, activate starts listening and streaming, deactivate
stops streaming (the hub falls back to its own curve after two periods). With ``autostart``
(default) it configures and activates itself. Safety is not this node's: hub_driver keeps every
limit and refuses what breaks one (flm_common.setpoint_stream).
"""

from __future__ import annotations

import gc
import math
import struct
import time
from collections import deque
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory

from flm_common import contract
from flm_common.device_node import DeviceNode
from flm_common.diagnostics import OK, WARN, publish_guarded, report
from flm_common.message_templates import range_template, stream_message
from flm_common.node_main import parameter_usage, run_node
from flm_common.parameter_table import Param
from flm_common.parameter_table import parameters_markdown as parameter_table_markdown
from flm_common.realtime import THREAD_PRIORITY, Scheduling, ask_for_fifo
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.setpoint_stream import StreamedSetpoint
from flm_common.stamps import header_stamp_ns
from flm_common.thread_timing import prompt_thread_switching
from flm_sim.control.lqg_step import GAIN_KEYS, ONE_LASER_KEYS, LqgGains
from flm_sim.control.runner import ControlRunner, OutSetpoint, RunnerSettings

__all__ = ["PARAMETERS", "VibrationControllerNode", "main", "parameters_markdown"]

_BIG = 1e12  # the gains' range: any finite number

PARAMETERS: tuple[Param, ...] = (
    Param("autostart", True, "configure and activate by itself at start"),
    Param("lqg.rate_hz", 500.0, "the control rate the gains were designed for [Hz] (flm "
          "control design)", 20.0, 5000.0),
    Param("lqg.states", 0, "the model's order (flm control design)", 0, 1000),
    *(Param(f"lqg.{key}", (), f"the design's {key} (flm control design; row-major)", -_BIG,
            _BIG) for key in GAIN_KEYS),
    *(Param(f"lqg.{key}", (), f"the observer's gain with the {key.removeprefix('m_without_')} "
            "laser lost (flm control design; row-major; empty: a lost laser stops the "
            "control)", -_BIG, _BIG) for key in ONE_LASER_KEYS),
    Param("lqg.laser_lag_s", 0.002, "the lasers' output lag the design assumed [s]: a "
          "sample's stamp plus it is the DAQ's instant, the step's time", 0.0, 0.05),
    Param("lqg.design", "", "what the gains were designed for (flm control design writes it)"),
    Param("tail_s", 1.5, "how long after the move's end it controls [s] (hub_driver's "
          "stream.tail_s)", 0.0, 60.0),
    Param("max_correction_deg", 10.0, "it stops when its correction would pass this [deg] "
          "(hub_driver refuses beyond its own stream.max_correction_deg)", 0.01, 45.0),
    Param("stall_s", 0.05, "a laser without a sample this long is lost [s] (the DAQ "
          "delivers in 4 ms bursts, the two lasers apart)",
          0.001, 1.0),
    Param("max_sample_age_s", 0.025, "a laser sample stepped this long after its DAQ instant "
          "stops the control [s] (the design assumed a few ms: corrections from samples "
          "that stale drive the link)", 0.002, 1.0),
    Param("max_accel_rad_s2", 9.0, "the move's and the correction's acceleration together "
          "stay within this [rad/s^2]: under hub_driver's limits.max_acceleration_rad_s2, "
          "which refuses a setpoint beyond it", 0.01, 1000.0),
    Param("hub_rate_hz", 250.0, "the hub's control rate (hub_driver's control_rate_hz) [Hz]: "
          "its hub/reference samples lie on that grid", 1.0, 1000.0),
    THREAD_PRIORITY,  # the executor's thread, which runs the step
)

_RANGE = struct.Struct("<f")


def parameters_markdown() -> str:
    """docs/control.md's table of the node's parameters (generated)."""
    return parameter_table_markdown(PARAMETERS)


class VibrationControllerNode(DeviceNode):
    """The ``vibration_controller`` lifecycle node."""

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's LifecycleNode (tests pass ``parameter_overrides``)."""
        super().__init__("vibration_controller", **kwargs)
        self.values = declare_parameters(self, PARAMETERS)
        self.runner: ControlRunner | None = None
        self.scheduling: Scheduling | None = None
        self._subscriptions: list[Any] = []
        #: laser stamp -> setpoint published [s], the last few thousand (for /diagnostics)
        self.latencies: deque[float] = deque(maxlen=5000)
        self._range_offset = range_template(contract.FRAME_LASER_TIP.name).fields[2].offset
        self._range_size = range_template(contract.FRAME_LASER_TIP.name).size
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self.create_timer(1.0, self._publish_diagnostics)
        if self.values["autostart"] and \
                self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    # -- lifecycle ---------------------------------------------------------------------------
    def configure_device(self) -> bool:
        """Load and check the gains; make the stream's publisher."""
        values = {key.removeprefix("lqg."): self.get_parameter(key).value
                  for key in (p.name for p in PARAMETERS) if key.startswith("lqg.")}
        try:
            gains = LqgGains.from_parameters(values)
        except ValueError as exc:
            self.get_logger().error(f"no controller to run: {exc}")
            return False
        settings = RunnerSettings(float(values["laser_lag_s"]), float(self.values["tail_s"]),
                                  math.radians(float(self.values["max_correction_deg"])),
                                  float(self.values["stall_s"]),
                                  1.0 / float(self.values["hub_rate_hz"]),
                                  float(self.values["max_accel_rad_s2"]),
                                  float(self.values["max_sample_age_s"]))
        self.runner = ControlRunner(gains, settings)
        self.stream_pub = self.data_publisher(
            JointTrajectory, contract.TOPIC_HUB_SETPOINT_STREAM.name,
            qos_profile(contract.TOPIC_HUB_SETPOINT_STREAM))
        self.get_logger().info(f"gains loaded: {gains.states} states at {gains.rate_hz:g} Hz, "
                               + ("either laser may be lost" if gains.one_laser else
                                  "a lost laser stops the control (no one-laser observer)")
                               + f"; {values['design'] or 'design unknown'}")
        return True

    def activate_device(self) -> bool:
        """Listen to the hub and the lasers; the step's thread asks for its priority."""
        # everything built so far lives for the whole run: out of the collector's way, so that
        # its full collections stay short against the 2 ms period (as the twin does)
        gc.collect()
        gc.freeze()
        prompt_thread_switching()
        self.scheduling = ask_for_fifo(int(self.values["thread_priority"]))
        if self.scheduling.granted:
            self.get_logger().info(f"control step: {self.scheduling.text()}")
        elif self.values["thread_priority"]:
            self.get_logger().warning(f"control step: {self.scheduling.text()}")
        sub = self.create_subscription
        self._subscriptions = [
            sub(Range, contract.TOPIC_LASER_TIP.name, self._on_tip,
                qos_profile(contract.TOPIC_LASER_TIP), raw=True),
            sub(Range, contract.TOPIC_LASER_MID.name, self._on_mid,
                qos_profile(contract.TOPIC_LASER_MID), raw=True),
            sub(JointState, contract.TOPIC_JOINT_STATES.name, self._on_joint,
                qos_profile(contract.TOPIC_JOINT_STATES), raw=True),
            sub(JointState, contract.TOPIC_HUB_REFERENCE.name, self._on_reference,
                qos_profile(contract.TOPIC_HUB_REFERENCE), raw=True),
            sub(Bool, contract.TOPIC_HUB_MOVING.name, self._on_moving,
                qos_profile(contract.TOPIC_HUB_MOVING)),
            sub(DiagnosticArray, contract.TOPIC_HUB_RESULT.name, self._on_result,
                qos_profile(contract.TOPIC_HUB_RESULT)),
        ]
        return True

    def deactivate_device(self) -> None:
        """Stop listening: nothing more streams (the hub falls back after two periods)."""
        for s in self._subscriptions:
            self.destroy_subscription(s)
        self._subscriptions = []

    def release(self) -> None:
        """Forget the gains."""
        self.deactivate_device()
        self.runner = None

    # -- messages ----------------------------------------------------------------------------
    def _on_tip(self, data: bytes) -> None:
        self._on_laser(0, data)

    def _on_mid(self, data: bytes) -> None:
        self._on_laser(1, data)

    def _on_laser(self, which: int, data: bytes) -> None:
        runner = self.runner
        if runner is None:
            return
        if len(data) == self._range_size:
            value = _RANGE.unpack_from(data, self._range_offset)[0]
            stamp = header_stamp_ns(data)
        else:  # not the contract's layout (another frame id): the type support's reading
            msg = deserialize_message(data, Range)
            value, stamp = msg.range, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        phase = runner.phase
        for out in runner.on_laser(which, stamp, float(value), time.time_ns()):
            self._publish(out)
        if runner.watchdog.events:
            for text in runner.watchdog.events:
                self.get_logger().warning(text)
            runner.watchdog.events.clear()
            self._publish_diagnostics()
        if runner.phase == "stopped" and phase != "stopped":
            self.get_logger().error(f"control stopped: {runner.reason}; the hub falls back to "
                                    "its own curve")
            self._publish_diagnostics()

    def _on_joint(self, data: bytes) -> None:
        if self.runner is not None:
            msg = deserialize_message(data, JointState)
            if msg.position and msg.velocity:
                self.runner.on_joint(header_stamp_ns(data), msg.position[0], msg.velocity[0])

    def _on_reference(self, data: bytes) -> None:
        if self.runner is not None:
            msg = deserialize_message(data, JointState)
            if msg.position and msg.velocity and msg.effort:
                self.runner.on_reference(header_stamp_ns(data), msg.position[0],
                                         msg.velocity[0], msg.effort[0])

    def _on_result(self, msg: DiagnosticArray) -> None:
        if self.runner is None:
            return
        for status in msg.status:
            if status.name == contract.TOPIC_HUB_SETPOINT_STREAM.name and \
                    "fallback" in status.message:
                phase = self.runner.phase
                self.runner.on_hub_fallback(status.message)
                if self.runner.phase == "stopped" and phase != "stopped":
                    self.get_logger().warning(f"control stopped: {self.runner.reason}")

    def _on_moving(self, msg: Bool) -> None:
        if self.runner is not None:
            self.runner.on_moving(bool(msg.data), self.get_clock().now().nanoseconds)

    def _publish(self, out: OutSetpoint) -> None:
        self.stream_pub.publish(stream_message(out.stamp_ns, StreamedSetpoint(
            out.move_time, out.angle, out.rate, out.accel)))
        self.latencies.append(time.time_ns() * 1e-9 - out.stamp_ns * 1e-9)

    def _publish_diagnostics(self) -> None:
        runner = self.runner
        values: dict[str, object] = {"lifecycle_state": self.lifecycle_state()}
        level, message = WARN, f"lifecycle state {self.lifecycle_state()}"
        if runner is not None:
            values.update({"phase": runner.phase, "moves": runner.moves, "steps": runner.steps,
                           "stopped_because": runner.reason or "none"})
            level, message = OK, runner.phase
            if runner.watchdog.lost:
                values["lasers_lost"] = "; ".join(runner.watchdog.lost.values())
                if runner.phase == "controlling":
                    level, message = WARN, "controlling on one laser: " + \
                        "; ".join(runner.watchdog.lost.values())
            if runner.phase == "stopped":
                level, message = WARN, f"stopped: {runner.reason}"
            lat = sorted(self.latencies)
            if lat:
                p99 = lat[int(0.99 * (len(lat) - 1))]
                values["laser_stamp_to_setpoint_p99_ms"] = f"{1e3 * p99:.3f}"
            ages = sorted(runner.ages)
            if ages:
                # how late the steps come after their samples: with the hub's wait for its
                # cycle, what the design's latency must cover (flm control design
                # --latency-ms)
                values["step_delay_p50_ms"] = f"{1e3 * ages[len(ages) // 2]:.3f}"
                values["step_delay_p99_ms"] = f"{1e3 * ages[int(0.99 * (len(ages) - 1))]:.3f}"
        if self.scheduling is not None:
            values["scheduling"] = self.scheduling.text()
        publish_guarded(self, self.diagnostics,
                        report(self, "vibration_controller", "controller", level, message,
                               values))


def main(args: list[str] | None = None) -> int:
    """Run the vibration controller; the exit status."""
    return run_node(VibrationControllerNode, args,
                    usage=parameter_usage("vibration_controller", __doc__, PARAMETERS),
                    executor=EventsExecutor)


if __name__ == "__main__":
    raise SystemExit(main())
