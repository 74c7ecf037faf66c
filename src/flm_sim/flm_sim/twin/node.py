"""`twin`: the simulated rig on the rig's topics and services (docs/contract.md).

The node maps parameters onto flm_sim.twin.core and the core's samples onto the contract's
topics. Physics and publishing run in one thread paced by a monotonic clock (never an rclpy
timer at 1 kHz); service and trajectory callbacks only queue commands on the thread-safe core.
"""

from __future__ import annotations

import gc
import math
import threading
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Range, TimeReference
from std_msgs.msg import Bool
from visualization_msgs.msg import Marker

from flm_common import contract
from flm_common.clock import SYSTEM_CLOCK
from flm_common.clock import Clock as HostClock
from flm_common.diagnostics import OK, WARN, publish_guarded, report
from flm_common.hub_interface import HubInterface
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import HubMove, MoveLimits
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.realtime import Scheduling, ask_for_fifo
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.setpoint_stream import StreamedSetpoint, stream_values
from flm_common.stamps import run_epoch_ns
from flm_common.thread_timing import prompt_thread_switching
from flm_common.trajectory import Move345
from flm_sim.design.residual_modes import shaper_modes
from flm_sim.physics.cable_state import cable_state
from flm_sim.physics.chain import warm_up
from flm_sim.physics.config import ConfigError
from flm_sim.physics.kernel_cache import announce
from flm_sim.physics.modes import first_mode
from flm_sim.twin.core import CHUNK_STEPS, TwinEngine
from flm_sim.twin.messages import chunk_messages, initial_messages, stamp
from flm_sim.twin.pacer import TwinPacer
from flm_sim.twin.parameters import PARAMETERS, twin_config, twin_settings

__all__ = ["MESSAGE_TYPES", "STOP_GRACE_S", "TwinNode", "main"]

#: wall time left to DDS to deliver the last messages before the node exits by itself [s]
STOP_GRACE_S = 1.0

MESSAGE_TYPES = {
    contract.TOPIC_JOINT_STATES: JointState, contract.TOPIC_HUB_REFERENCE: JointState,
    contract.TOPIC_HUB_MOVING: Bool, contract.TOPIC_LASER_TIP: Range,
    contract.TOPIC_LASER_MID: Range, contract.TOPIC_TRIGGER: TimeReference,
    contract.TOPIC_TWIN_CURVE: Marker, contract.TOPIC_TWIN_TENSIONS: JointState,
    contract.TOPIC_TWIN_CABLES: Marker,
}


class TwinNode(Node):
    """The ``twin`` node: the physics paced against the clock, the rig's topics and hub services."""

    def __init__(self, clock: HostClock = SYSTEM_CLOCK, **kwargs: Any) -> None:
        """``clock`` paces the simulation against wall time (tests may pass a simulated one);
        ``kwargs`` go to rclpy's Node."""
        super().__init__("twin", **kwargs)
        self.clock = clock
        values = declare_parameters(self, PARAMETERS)
        try:
            config = twin_config(values)
            self.engine = TwinEngine(config, twin_settings(values, config))
        except ConfigError as exc:
            raise StartupError(str(exc)) from exc
        self.speed = float(values["speed"])
        self.startup_delay = float(values["startup_delay_s"])
        self.wait_for_subscribers = float(values["wait_for_subscribers_s"])
        #: what the physics thread is doing, for /diagnostics
        self.phase = "starting"
        self.autostart_at = float(values["autostart_move_at_s"])
        self.stop_after = float(values["stop_after_s"])
        self.cable_names = self.engine.model.cable_names
        self.pubs = {spec.name: self.create_publisher(cls, spec.name, qos_profile(spec))
                     for spec, cls in MESSAGE_TYPES.items()}
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self.clock_pub = (self.create_publisher(Clock, contract.TOPIC_CLOCK.name,
                                                qos_profile(contract.TOPIC_CLOCK))
                          if self.speed != 1.0 else None)
        #: the shaper's modes (Hz, damping ratio) for each move (delta, duration) asked of
        self._shaper_modes: dict[tuple[float, float], list[tuple[float, float]]] = {}
        self.hub = HubInterface(self, self, float(values["commands.min_interval_s"]))
        # the executor's thread (this one: run_node spins where the node is made) serves a
        # vibration controller's 500 Hz stream: just below the physics, else the physics
        # starves it of the interpreter and the stream arrives up to 5 ms late
        priority = int(values["thread_priority"])
        self.executor_scheduling = ask_for_fifo(priority - 1) if priority > 1 else None
        self.create_timer(1.0, self._publish_diagnostics)
        self.pacer: TwinPacer | None = None
        self._cpu_start = time.thread_time()
        self._running = True
        #: what the physics thread runs with, once it started (flm_common.realtime)
        self.scheduling: Scheduling | None = None
        #: the cable state for the move parameters and the first mode's frequency [Hz]
        self.cables: tuple[str, float] | None = None
        self._thread = threading.Thread(target=self._run, name="twin-physics", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"twin: preset {values['preset']}, {config.cables.pairs} pair(s), payload "
            f"{config.payload.mass} kg, N = {config.link.segments}, speed {self.speed:g}")

    # -- commands: HubCore (flm_common.hub_interface checks and answers, as for hub_driver) --
    def hub_move(self, target: float, duration: float, shaper: ShaperSpec | None = None,
                 controlled: bool = False) -> HubMove:
        """hub/move on the twin."""
        return self.engine.command_move(target, duration, shaper, controlled)

    def hub_stream(self, setpoint: StreamedSetpoint) -> str | None:
        """hub/setpoint_stream on the twin: the engine's stream, by hub_driver's rules."""
        return self.engine.stream(setpoint)

    def hub_model_modes(self, target: float,
                        duration: float) -> Sequence[tuple[float, float]] | None:
        """The modes (frequency, damping) that carry the twin's own residual at the tip after
        this move (flm_sim.design.residual_modes, as flm shape designs), for a shaper given
        none; logged with the cable state the first time a move asks."""
        delta = target - self.engine.reference_at(self.engine.time)[0]
        key = (round(delta, 9), round(duration, 9))
        if key not in self._shaper_modes:
            move = Move345(0.0, delta, duration)
            modes = shaper_modes(self.engine.config, move)
            self._shaper_modes[key] = modes
            self.get_logger().info(
                "shaper design: " + ", ".join(f"{hz:.3f} Hz (zeta {z:.3g})" for hz, z in modes)
                + f"; cables: {cable_state(self.engine.config, move).describe()}")
        return self._shaper_modes[key]

    def hub_trajectory_start(self) -> tuple[float, MoveLimits, bool]:
        """The reference's angle now, the limits and whether a move runs, for hub/trajectory."""
        return (self.engine.reference_at(self.engine.time)[0], self.engine.settings.limits,
                self.engine.moving)

    def hub_enable(self, on: bool) -> str:
        """hub/enable on the twin."""
        self.engine.enable(on)
        return "torque on, armed" if on else "torque off, disarmed"

    def hub_stop(self) -> bool:
        """hub/stop on the twin."""
        return self.engine.stop()

    def hub_reboot(self) -> str:
        """hub/reboot on the twin: as the servo, the torque left off."""
        self.engine.enable(False)  # as the servo: a reboot leaves the torque off
        return "rebooted (the twin has no hardware error to clear); torque is off, call " \
               "hub/enable"

    # -- the physics thread --------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # the thread must say why it stopped, then end the node
            if not self._running or not self.context.ok():
                return  # Ctrl-C or shutdown took the context while a message went out
            self.get_logger().fatal(f"twin physics stopped: {exc!r}")
            self._running = False
            rclpy.try_shutdown(context=self.context)

    def _loop(self) -> None:
        # load the compiled kernels before the clock starts, so the first steps do not stall;
        # then move everything that lives for the whole run out of the garbage collector's
        # way, so that its full collections stay short against the 1 ms publishing tick
        self.phase = "warming up: compiling the physics kernels"
        if announce(self.get_logger().info):
            self._publish_diagnostics()  # at once: not silent while it compiles
        warm_up()
        # what the twin rings at, as flm modes reports it: its cable state for its own move,
        # and the first mode in that state's variant (on /diagnostics)
        config = self.engine.config
        move = Move345(0.0, math.radians(float(self.get_parameter("move.target_deg").value)),
                       float(self.get_parameter("move.duration_s").value))
        self.cables = (cable_state(config, move).state, first_mode(config)[0])
        gc.collect()
        gc.freeze()
        # the executor's thread must hand the GIL back well inside the 1 ms tick
        prompt_thread_switching()
        # the rig's stand-in paced to wall time: its thread may run before the machine's other
        # work (flm_common.realtime); never at speed 0, where it would never sleep
        priority = int(self.get_parameter("thread_priority").value) if self.speed > 0 else 0
        self.scheduling = ask_for_fifo(priority)
        if self.scheduling.granted:
            self.get_logger().info(f"physics thread: {self.scheduling.text()}")
        else:
            self.get_logger().warning(f"physics thread: {self.scheduling.text()}")
        self.phase = "waiting for subscribers"
        deadline = self.clock.monotonic() + self.wait_for_subscribers
        while self._running and self.clock.monotonic() < deadline and not all(
                pub.get_subscription_count() > 0 for pub in self.pubs.values()):
            self.clock.sleep(0.01)
        initial = initial_messages()
        if self.wait_for_subscribers > 0.0 and self._running:
            # a subscriber this node sees may not see this node yet (discovery runs both ways,
            # each at its own pace on a loaded host), and would miss the first messages: the
            # initial ones go out now, and the clock starts once every reader acknowledged them
            for t, topic, data in initial:
                self._publish_message(t, topic, data)
            initial = []
            left = max(1.0, deadline - self.clock.monotonic())
            for pub in self.pubs.values():
                pub.wait_for_all_acked(Duration(seconds=left))
        self.phase = "starting"
        self.clock.sleep(self.startup_delay)
        self.phase = "running"
        # on real time, stamps are wall time; else simulated time (with /clock) from the wall
        # time at the start, as a batch run's (never ROS's unset time 0)
        epoch_ns = self.get_clock().now().nanoseconds if self.speed == 1.0 \
            else run_epoch_ns(self.clock)
        self.pacer = TwinPacer(
            self.engine, self.clock, self.speed,
            lambda chunk: chunk_messages(chunk, epoch_ns, self.cable_names),
            initial, self.autostart_at, self.stop_after, self._autostart_move)
        publish = self._publish_message
        # a controlled move's setpoints act from the step the engine computes next: with a
        # stream, the physics runs one step ahead of the clock instead of a chunk
        self.pacer.ahead_steps = lambda: 1 if self.get_parameter("stream.enabled").value \
            else CHUNK_STEPS
        while self._running and self.context.ok():
            if not self.pacer.step(publish):
                self.get_logger().info(f"stop_after_s reached at t = {self.stop_after:.3f} s")
                self.clock.sleep(STOP_GRACE_S)  # reliable delivery of the last messages
                rclpy.try_shutdown(context=self.context)
                return
            if self.clock_pub is not None:
                self.clock_pub.publish(Clock(clock=stamp(epoch_ns, self.pacer.now_sim)))
            while self.engine.stream_events:
                _, text = self.engine.stream_events.pop(0)
                self.get_logger().warning(text)
                self.hub.log(contract.TOPIC_HUB_SETPOINT_STREAM.name, False, text)

    def _publish_message(self, t: float, topic: str, msg: Any) -> None:
        self.pubs[topic].publish(msg)

    def _autostart_move(self) -> None:
        # a move the user scheduled by parameter: the node arms itself for it
        self.engine.enable(True)
        self.hub.move(math.radians(self.get_parameter("move.target_deg").value),
                      float(self.get_parameter("move.duration_s").value),
                      "autostart_move_at_s", shaped=True)

    def _publish_diagnostics(self) -> None:
        lags = list(self.pacer.lags) if self.pacer is not None else []
        worst = max(lags) if lags else 0.0
        level = OK if worst < 0.005 and not self.phase.startswith("warming up") else WARN
        values = {"sim_time_s": f"{self.engine.time:.3f}", "moving": self.engine.moving,
                  "torque_enabled": self.engine.enabled,
                  "max_publish_lag_ms": f"{1e3 * worst:.3f}",
                  "physics_thread_cpu_s": f"{time.thread_time() - self._cpu_start:.3f}"}
        if self.scheduling is not None:
            values["scheduling"] = self.scheduling.text()
        values.update(stream_values(self.engine.stream_state, self.engine.last_stream))
        values["stream_setpoints_taken"] = self.hub.stream_taken
        values["stream_setpoints_refused"] = sum(self.hub.stream_refused.values())
        lags = sorted(self.engine.stream_lags)
        if lags:
            values["stream_arrival_p99_ms"] = f"{1e3 * lags[int(0.99 * (len(lags) - 1))]:.3f}"
            values["stream_arrival_max_ms"] = f"{1e3 * lags[-1]:.3f}"
        if self.cables is not None:
            values["cable_state"] = self.cables[0]
            values["first_mode_hz"] = f"{self.cables[1]:.4f}"
        publish_guarded(self, self.diagnostics,
                        report(self, "twin", "twin", level,
                               self.phase if self._running else "stopped", values))

    def destroy_node(self) -> None:
        """Stop the physics thread, then destroy the node."""
        self._running = False
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the twin; the exit status."""
    # events, not a wait set: a vibration controller's 500 Hz hub/setpoint_stream is served
    # within the period (a wait-set executor delivered it up to 6 ms late beside the physics)
    return run_node(TwinNode, args, usage=parameter_usage("twin", __doc__, PARAMETERS),
                    executor=EventsExecutor)


if __name__ == "__main__":
    raise SystemExit(main())
