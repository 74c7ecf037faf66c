"""`hub_driver`: the H54 servo of the rig as a lifecycle node on the README's contract.

The node maps parameters (flm_driver.hub_parameters) onto the bus (flm_driver.hub_bus) and the
control loop (flm_driver.hub_control), and the loop's samples onto topics. Lifecycle:
configure opens the port, identifies and configures the servo and checks the limits against
the servo's own; activate holds the present position, then turns torque on and starts the loop;
deactivate stops it, lowers the trigger and (by default) turns torque off; cleanup and shutdown
release the port. With ``autostart`` (default) it configures and activates itself.
"""

from __future__ import annotations

import math
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.device_node import DeviceNode
from flm_common.diagnostics import ERROR, OK, WARN, publish_guarded, report
from flm_common.hub_interface import HubInterface
from flm_common.hub_interface_parameters import move_limits
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import HubMove, MoveLimits, MoveRejected
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import ParameterError
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.stamps import from_ns
from flm_common.thread_timing import prompt_thread_switching
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from flm_common import contract
from flm_driver.control_table import hardware_error_text
from flm_driver.hub_bus import BusError, HubBus, latency_warning
from flm_driver.hub_control import ControlSettings, HubController, Sample
from flm_driver.hub_parameters import HUB_DRIVER, check_hub_driver

#: how long the servo needs after a Reboot before it answers again [s]
REBOOT_WAIT_S = 0.5
#: after the adapter is lost, with autostart: how often to try configuring again [s]
RECONNECT_PERIOD_S = 2.0


class HubDriverNode(DeviceNode):
    def __init__(self, clock: Clock = SYSTEM_CLOCK, **kwargs: Any) -> None:
        """``clock`` paces the control loop and stamps its samples (tests pass a simulated
        one); ``kwargs`` go to rclpy's LifecycleNode (tests pass ``parameter_overrides``)."""
        super().__init__("hub_driver", **kwargs)
        self.clock = clock
        raw = declare_parameters(self, HUB_DRIVER)
        try:
            self.values = check_hub_driver(raw)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        self.bus: HubBus | None = None
        self.controller: HubController | None = None
        self.servo_limits_text = ""
        self.last_error = ""
        self._moving_published: bool | None = None
        self._lost = False
        self._lost_reason = ""
        self._last_retry = 0.0
        self._health: dict[str, float] = {}
        self._pub_lock = threading.Lock()
        self.joint_pub = self.create_publisher(JointState, contract.TOPIC_JOINT_STATES.name,
                                               qos_profile(contract.TOPIC_JOINT_STATES))
        self.reference_pub = self.create_publisher(JointState, contract.TOPIC_HUB_REFERENCE.name,
                                                   qos_profile(contract.TOPIC_HUB_REFERENCE))
        self.moving_pub = self.create_publisher(Bool, contract.TOPIC_HUB_MOVING.name,
                                                qos_profile(contract.TOPIC_HUB_MOVING))
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self.hub = HubInterface(self, self, float(self.values["commands.min_interval_s"]))
        self.create_timer(1.0, self._on_second)
        if self.values["autostart"] and not self._start():
            # a servo powered later, or a busy bus at start: keep trying, as after a loss
            self._lost = True
            self._lost_reason = self._lost_reason or "no servo at start"

    def _start(self) -> bool:
        """configure and activate (autostart): True when active. A reply lost while activating
        (a busy bus) must not leave the node inactive for good: it goes back to unconfigured,
        to be tried again as after a loss."""
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            return False
        if self.trigger_activate() == TransitionCallbackReturn.SUCCESS:
            return True
        self._lost, self._lost_reason = True, self.last_error or "activate failed"
        self.trigger_cleanup()
        return False

    # -- lifecycle ---------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        v = self.values
        bus = HubBus(v["port"], int(v["baud"]), int(v["servo_id"]), v["model"],
                     int(v["trigger_port"]), self.clock)
        try:
            latency = int(v["latency_timer_ms"])
            bus.open(latency if latency >= 0 else None)
            warning = latency_warning(v["port"])
            if warning:
                self.get_logger().warning(warning)
            bus.configure()
            limits = self._checked_limits(bus)
        except (BusError, ValueError) as exc:
            bus.close()
            if self._lost:
                return self._fail(f"{self._lost_reason}; reconnecting every "
                                  f"{RECONNECT_PERIOD_S:g} s: {exc}")
            return self._fail(f"configure: {exc}")
        self.bus = bus
        assert bus.table is not None  # configure() identified the model
        self.controller = HubController(
            bus, ControlSettings(float(v["control_rate_hz"]), math.radians(v["zero_deg"]),
                                 int(v["max_consecutive_failures"])), limits,
            self._publish_sample, self._on_controller_event, self.clock)
        self._lost = False
        self.last_error = ""
        self.get_logger().info(f"configured: {bus.table.name} (model {bus.model_number}), id "
                               f"{bus.id} on {bus.port_name} at {bus.baud} baud; "
                               f"{self.servo_limits_text}")
        return TransitionCallbackReturn.SUCCESS

    def _checked_limits(self, bus: HubBus) -> MoveLimits:
        limits = move_limits(self.values)
        servo = bus.limits()
        zero = math.radians(self.values["zero_deg"])
        self.servo_limits_text = (f"servo limits {math.degrees(servo.min_position):.2f} .. "
                                  f"{math.degrees(servo.max_position):.2f} deg, "
                                  f"{servo.max_velocity:.3f} rad/s")
        if limits.min_position + zero < servo.min_position - 1e-9 or \
                limits.max_position + zero > servo.max_position + 1e-9:
            raise ValueError(
                f"limits.min_deg/max_deg + zero_deg span "
                f"{math.degrees(limits.min_position + zero):.2f} .. "
                f"{math.degrees(limits.max_position + zero):.2f} deg of servo angle, outside the "
                f"servo's own position limits ({self.servo_limits_text}); narrow the limits")
        if servo.max_velocity > 0 and limits.max_velocity > servo.max_velocity + 1e-9:
            raise ValueError(f"limits.max_velocity_rad_s {limits.max_velocity:g} exceeds the "
                             f"servo's Velocity Limit {servo.max_velocity:.3f} rad/s")
        return limits

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        # the control thread, woken for its cycle, must not wait 5 ms for the executor's GIL
        prompt_thread_switching()
        controller = self.controller
        assert controller is not None  # configured before activated
        try:
            controller.start(torque_on=False)
        except BusError as exc:
            return self._fail(f"activate: {exc}")
        self._publish_moving(False)
        # active is not armed: no motion until hub/enable (a fault disarms again)
        self.get_logger().info(f"active at {math.degrees(controller.hold):.3f} deg, "
                               f"{controller.settings.rate_hz:g} Hz; disarmed (torque "
                               "off): call hub/enable to arm")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        return super().on_deactivate(state)

    def _fail(self, text: str) -> TransitionCallbackReturn:
        self.last_error = text
        self.get_logger().error(text)
        return TransitionCallbackReturn.FAILURE

    def _stop_loop(self) -> None:
        """End the loop, trigger low, torque off (by parameter). Safe to call twice and on a
        dead bus."""
        controller = self.controller
        if controller is None:
            return
        controller.stop()
        controller.join()
        if self.bus is not None and self.bus.is_open and not self._lost:
            try:
                self.bus.set_trigger(False)
                if self.values["torque_off_on_exit"]:
                    self.bus.set_torque(False)
                    controller.enabled = False
            except BusError as exc:
                self.get_logger().warning(f"could not leave the servo safe: {exc}")
        self._publish_moving(False)

    def release(self) -> None:
        self._stop_loop()
        if self.bus is not None:
            self.bus.close()
        self.bus = None
        self.controller = None

    # -- samples -----------------------------------------------------------------------------
    def _publish_sample(self, sample: Sample) -> None:
        # stamped when the servo sampled (the read's request) and when the setpoint went out,
        # not when the callback runs
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = from_ns(self.clock.stamp_ns(sample.t))
        msg.name = [contract.JOINT_NAME]
        msg.position = [sample.position]
        msg.velocity = [sample.velocity]
        msg.effort = [sample.effort]
        self._publish(self.joint_pub, msg)
        if sample.reference is not None:
            ref = JointState()
            ref.header.stamp.sec, ref.header.stamp.nanosec = from_ns(
                self.clock.stamp_ns(sample.setpoint_t))
            ref.name = [contract.JOINT_NAME]
            ref.position, ref.velocity, ref.effort = ([x] for x in sample.reference)
            self._publish(self.reference_pub, ref)
        # true from the first setpoint to the last, like the trigger it was sent with
        self._publish_moving(sample.moving and sample.trigger)

    def _publish_moving(self, moving: bool) -> None:
        with self._pub_lock:
            if moving == self._moving_published:
                return
            self._moving_published = moving
        self._publish(self.moving_pub, Bool(data=moving))

    def _publish(self, publisher: object, msg: object) -> None:
        # the control thread and the shutdown path may publish while rclpy shuts down
        publish_guarded(self, publisher, msg)

    def _on_controller_event(self, level: str, text: str) -> None:
        self.last_error = text if level == "error" else self.last_error
        if level == "error":  # one call site per severity (rclpy insists)
            self.get_logger().error(text)
        else:
            self.get_logger().warning(text)
        self._publish_moving(False)

    # -- commands ----------------------------------------------------------------------------
    def _active_controller(self) -> HubController:
        state = self.lifecycle_state()
        if self.controller is None or state != "active" or not self.controller.running:
            raise MoveRejected(f"rejected: hub_driver is not active (state: {state}); "
                               "configure and activate it")
        return self.controller

    # HubCore: what each command does here (flm_common.hub_interface checks and answers)
    def hub_move(self, target: float, duration: float,
                 shaper: ShaperSpec | None = None) -> HubMove:
        return self._active_controller().command_move(target, duration, shaper)

    def hub_model_mode(self) -> tuple[float, float] | None:
        return None  # no model of the link here: a shaper's mode is given by parameter

    def hub_trajectory_start(self) -> tuple[float, MoveLimits, bool]:
        controller = self._active_controller()
        return controller.hold, controller.limits, controller.moving

    def hub_enable(self, on: bool) -> str:
        """Arm (torque on, moves accepted) or disarm (stop, torque off)."""
        controller = self._active_controller()
        if on and controller.fault is not None:
            raise MoveRejected(f"rejected: the driver is in fault ({controller.fault}); call "
                               "hub/reboot")
        if not on:
            controller.stop()
        try:
            controller.arm(on)
        except BusError as exc:
            raise MoveRejected(f"rejected: {exc}") from exc
        return "torque on, armed" if on else "torque off, disarmed"

    def hub_stop(self) -> bool:
        return self.controller.stop() if self.controller is not None else False

    def hub_reboot(self) -> str:
        controller, bus = self.controller, self.bus
        if controller is None or bus is None or not bus.is_open:
            raise MoveRejected("rejected: the servo is not configured")
        was_running = controller.running
        controller.stop()
        controller.join()
        try:
            bus.reboot()
            self.clock.sleep(REBOOT_WAIT_S)
            bus.configure()
            controller.clear_fault()
            controller.enabled = False
            if was_running:
                controller.start(torque_on=False)
        except BusError as exc:
            raise MoveRejected(f"reboot failed: {exc}") from exc
        self.last_error = ""
        return "rebooted: hardware error cleared; torque is off, call hub/enable"

    # -- once a second: health, and recovery after a lost adapter ----------------------------
    def _on_second(self) -> None:
        state = self.lifecycle_state()
        controller = self.controller
        if controller is not None and state == "active" and not controller.running:
            # the loop ended on a dead bus: release the port; configure reopens it
            self._lost = True
            self._lost_reason = controller.fault or "the bus failed"
            self.trigger_deactivate()
            self.trigger_cleanup()
            state = self.lifecycle_state()
        if self._lost and state == "unconfigured" and self.values["autostart"] and \
                self.clock.monotonic() - self._last_retry > RECONNECT_PERIOD_S:
            self._last_retry = self.clock.monotonic()
            # active is not armed: activating by itself cannot move the arm
            if self._start():
                self.get_logger().info("the servo answers again: active, disarmed; call "
                                       "hub/enable to arm")
        bus = self.bus
        if controller is not None and controller.running and bus is not None:
            try:
                self._health = controller.on_bus(bus.health)  # type: ignore[assignment]
            except BusError as exc:  # the loop's own fault handling decides what this means
                self.get_logger().debug(f"health read failed: {exc}")
        self._publish_diagnostics(state)

    def _publish_diagnostics(self, state: str) -> None:
        controller = self.controller
        fault = controller.fault if controller is not None else None
        if fault or (state != "active" and self.last_error):
            level, message = ERROR, fault or self.last_error
        elif state != "active":
            level, message = WARN, f"lifecycle state {state}"
        else:
            level, message = OK, "active"
        values: dict[str, object] = {"lifecycle_state": state}
        if self.bus is not None and self.bus.table is not None:
            values["model"] = f"{self.bus.table.name} ({self.bus.model_number})"
        if self._health:
            values.update({
                "temperature_c": f"{self._health['temperature_c']:g}",
                "input_voltage_v": f"{self._health['input_voltage_v']:.1f}",
                "hardware_error": hardware_error_text(int(self._health["hardware_error"]))})
        if controller is not None:
            figures = controller.loop_figures()
            stats = controller.stats
            values.update({"loop_rate_hz": f"{figures['rate_hz']:.1f}",
                           "loop_jitter_p99_ms": f"{figures['jitter_p99_ms']:.3f}",
                           "read_failures": stats.read_failures,
                           "retries_recovered": stats.retries_recovered,
                           "aborted_moves": stats.aborted_moves,
                           "torque_enabled": controller.enabled, "moving": controller.moving})
        self._publish(self.diagnostics, report(self, "servo", "H54", level, message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(HubDriverNode, args,
                    usage=parameter_usage("hub_driver", __doc__, HUB_DRIVER))


if __name__ == "__main__":
    raise SystemExit(main())
