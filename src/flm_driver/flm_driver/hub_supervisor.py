"""hub_driver's policy, without ROS: the servo opened, identified and configured, hub_driver's
limits checked against the servo's own, the control loop started and left safe, the fault latch
cleared by a reboot, the reconnect after a lost adapter (on the supervisor's clock) and what the
node's /diagnostics say. The node (flm_driver.hub_driver_node) maps lifecycle transitions,
commands and the once-a-second tick onto it, and its samples and status onto topics.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from flm_common.clock import Clock
from flm_common.health import ERROR, OK, WARN, Status
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import HubMove, MoveLimits, MoveRejected
from flm_common.setpoint_stream import StreamedSetpoint, stream_values
from flm_driver.control_table import hardware_error_text
from flm_driver.errors import BusError, SupervisorError
from flm_driver.hub_bus import HubBus, latency_warning
from flm_driver.hub_control import ControlSettings, HubController, Sample
from flm_driver.hub_parameters import HubDriverSettings

__all__ = ["REBOOT_WAIT_S", "RECONNECT_PERIOD_S", "HubSupervisor", "check_limits"]

#: how long the servo needs after a Reboot before it answers again [s]
REBOOT_WAIT_S = 0.5
#: after the adapter is lost, with autostart: how often to try configuring again [s]
RECONNECT_PERIOD_S = 2.0


def check_limits(limits: MoveLimits, zero: float, servo_min: float, servo_max: float,
                 servo_velocity: float, servo_text: str) -> None:
    """hub_driver's ``limits.*`` (hub frame, zero at ``zero`` servo angle) must lie inside the
    servo's own position and velocity limits: ValueError naming the one that does not."""
    if limits.min_position + zero < servo_min - 1e-9 or \
            limits.max_position + zero > servo_max + 1e-9:
        raise ValueError(
            f"limits.min_deg/max_deg + zero_deg span "
            f"{math.degrees(limits.min_position + zero):.2f} .. "
            f"{math.degrees(limits.max_position + zero):.2f} deg of servo angle, outside the "
            f"servo's own position limits ({servo_text}); narrow the limits")
    if servo_velocity > 0 and limits.max_velocity > servo_velocity + 1e-9:
        raise ValueError(f"limits.max_velocity_rad_s {limits.max_velocity:g} exceeds the "
                         f"servo's Velocity Limit {servo_velocity:.3f} rad/s")


class HubSupervisor:
    """hub_driver's policy on a clock, without ROS: configure (open, identify, configure the
    servo, check the limits), activate (the loop started, disarmed), the commands into the
    loop, the reboot that clears a fault, the reconnect after a lost adapter, and the status
    /diagnostics reports. The arm's safety state itself is the loop's (flm_driver.hub_safety)."""

    def __init__(self, settings: HubDriverSettings, clock: Clock,
                 on_sample: Callable[[Sample], None],
                 on_event: Callable[[str, str], None],
                 bus_factory: Callable[..., HubBus] = HubBus) -> None:
        """``settings``: hub_driver's checked parameters (flm_driver.hub_parameters);
        ``on_sample``: each control cycle's sample; ``on_event(level, text)``: a warning or an
        error to log (and, from the loop, a move that ended)."""
        self.settings = settings
        self.clock = clock
        self.on_sample = on_sample
        self.on_event = on_event
        self.bus_factory = bus_factory
        self.bus: HubBus | None = None
        self.controller: HubController | None = None
        self.servo_limits_text = ""
        self.last_error = ""
        #: the adapter was lost (or no servo answered at start): configure is retried
        self.lost = False
        self.lost_reason = ""
        self._last_retry = -math.inf
        self.health: dict[str, float] = {}

    # -- lifecycle ---------------------------------------------------------------------------
    def configure(self) -> str:
        """Open the port, identify and configure the servo, check the limits: the text to log.
        SupervisorError (the port closed again) says why not."""
        v = self.settings
        bus = self.bus_factory(v.port, v.baud, v.servo_id, v.model, v.trigger_port, self.clock)
        try:
            latency = v.latency_timer_ms
            bus.open(latency if latency >= 0 else None)
            warning = latency_warning(v.port)
            if warning:
                self.on_event("warning", warning)
            bus.configure()
            limits = self._checked_limits(bus)
        except (BusError, ValueError) as exc:
            bus.close()
            if self.lost:
                raise self._failure(f"{self.lost_reason}; reconnecting every "
                                    f"{RECONNECT_PERIOD_S:g} s: {exc}") from exc
            raise self._failure(f"configure: {exc}") from exc
        self.bus = bus
        assert bus.table is not None  # configure() identified the model
        self.controller = HubController(
            bus, ControlSettings(v.control_rate_hz, v.zero, v.max_consecutive_failures,
                                 v.min_silence_s, v.thread_priority, v.stream), limits,
            self.on_sample, self.on_event, self.clock)
        self.lost = False
        self.last_error = ""
        return (f"configured: {bus.table.name} (model {bus.model_number}), id {bus.id} on "
                f"{bus.port_name} at {bus.baud} baud; {self.servo_limits_text}")

    def _checked_limits(self, bus: HubBus) -> MoveLimits:
        limits = self.settings.limits
        servo = bus.limits()
        self.servo_limits_text = (f"servo limits {math.degrees(servo.min_position):.2f} .. "
                                  f"{math.degrees(servo.max_position):.2f} deg, "
                                  f"{servo.max_velocity:.3f} rad/s")
        check_limits(limits, self.settings.zero, servo.min_position,
                     servo.max_position, servo.max_velocity, self.servo_limits_text)
        return limits

    def activate(self) -> str:
        """Hold the present position and start the loop, disarmed: the text to log."""
        controller = self.controller
        assert controller is not None  # configured before activated
        try:
            controller.start(torque_on=False)
        except BusError as exc:
            raise self._failure(f"activate: {exc}") from exc
        # active is not armed: no motion until hub/enable (a fault disarms again)
        return (f"active at {math.degrees(controller.hold):.3f} deg, "
                f"{controller.settings.rate_hz:g} Hz; disarmed (torque off): call hub/enable "
                "to arm")

    def start_failed(self) -> None:
        """Activating failed (a reply lost on a busy bus): to be tried again as after a loss."""
        self.lost, self.lost_reason = True, self.last_error or "activate failed"

    def _failure(self, text: str) -> SupervisorError:
        self.last_error = text
        return SupervisorError(text)

    def stop_loop(self) -> None:
        """End the loop, trigger low, torque off (by parameter). Safe to call twice and on a
        dead bus."""
        controller = self.controller
        if controller is None:
            return
        controller.stop()
        controller.join()
        if self.bus is not None and self.bus.is_open and not self.lost:
            controller.leave_safe(self.settings.torque_off_on_exit)

    def release(self) -> None:
        """Stop the loop (servo left safe) and close the port."""
        self.stop_loop()
        if self.bus is not None:
            self.bus.close()
        self.bus = None
        self.controller = None

    # -- commands ----------------------------------------------------------------------------
    def active_controller(self, state: str) -> HubController:
        """The running controller, or MoveRejected naming the lifecycle state."""
        if self.controller is None or state != "active" or not self.controller.running:
            raise MoveRejected(f"rejected: hub_driver is not active (state: {state}); "
                               "configure and activate it")
        return self.controller

    def move(self, state: str, target: float, duration: float,
             shaper: ShaperSpec | None, controlled: bool = False) -> HubMove:
        """hub/move: a move through the running controller (``controlled``: it takes
        hub/setpoint_stream)."""
        return self.active_controller(state).command_move(target, duration, shaper,
                                                          controlled)

    def stream(self, state: str, setpoint: StreamedSetpoint) -> str | None:
        """A hub/setpoint_stream setpoint: None when taken, else the refusal's reason."""
        controller = self.controller
        if state != "active" or controller is None:
            return "not_streaming"
        return controller.stream(setpoint)

    def enable(self, state: str, on: bool) -> str:
        """Arm (torque on, moves accepted) or disarm (stop, torque off)."""
        controller = self.active_controller(state)
        if on and controller.enabled:
            # armed already: nothing goes to the bus (hub_safety: re-arming mid-move would
            # hold the present position and drop the trigger for a cycle)
            return "armed already (torque on): nothing changed"
        try:
            controller.arm(on)  # the safety state refuses a faulted driver (MoveRejected)
        except BusError as exc:
            raise MoveRejected(f"rejected: {exc}") from exc
        return "torque on, armed" if on else "torque off, disarmed"

    def stop(self) -> bool:
        """hub/stop: stop a running move; True if one ran."""
        controller = self.controller  # hub/stop runs on a thread of its own: read it once
        return controller.stop() if controller is not None else False

    def reboot(self) -> str:
        """Reboot the servo (clears a hardware error), configure it again, restart the loop
        disarmed if it ran."""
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
            controller.rebooted()
            if was_running:
                controller.start(torque_on=False)
        except BusError as exc:
            raise MoveRejected(f"reboot failed: {exc}") from exc
        self.last_error = ""
        return "rebooted: hardware error cleared; torque is off, call hub/enable"

    # -- once a second -----------------------------------------------------------------------
    def loop_died(self, state: str) -> bool:
        """True once the loop has ended on a dead bus while active: the node then deactivates
        and cleans up (releasing the port), and :meth:`retry_due` says when to configure."""
        controller = self.controller
        if controller is None or state != "active" or controller.running:
            return False
        self.lost = True
        self.lost_reason = controller.fault or "the bus failed"
        return True

    def retry_due(self, state: str) -> bool:
        """With autostart, after a loss: True every RECONNECT_PERIOD_S while unconfigured."""
        if not (self.lost and state == "unconfigured" and self.settings.autostart):
            return False
        now = self.clock.monotonic()
        if now - self._last_retry <= RECONNECT_PERIOD_S:
            return False
        self._last_retry = now
        return True

    def poll_health(self) -> None:
        """Read temperature, voltage and the hardware error between the loop's cycles."""
        controller, bus = self.controller, self.bus
        if controller is None or not controller.running or bus is None:
            return
        try:
            health = controller.on_bus(bus.health)
        except BusError as exc:  # the loop's own fault handling decides what this means
            self.on_event("debug", f"health read failed: {exc}")
            return
        assert isinstance(health, dict)
        self.health = health

    def status(self, state: str) -> Status:
        """The driver's /diagnostics status: level, message and the loop's and servo's figures."""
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
        if self.health:
            values.update({
                "temperature_c": f"{self.health['temperature_c']:g}",
                "input_voltage_v": f"{self.health['input_voltage_v']:.1f}",
                "hardware_error": hardware_error_text(int(self.health["hardware_error"]))})
        if controller is not None:
            figures = controller.loop_figures()
            stats = controller.stats
            values.update({"loop_rate_hz": f"{figures['rate_hz']:.1f}",
                           # what a sync read waits for its reply: 2 x the adapter's latency
                           # timer + 2 ms (the SDK's rule)
                           "read_timeout_ms": f"{self.bus.read_timeout_ms:g}"
                           if self.bus is not None else "unknown",
                           "loop_jitter_p99_ms": f"{figures['jitter_p99_ms']:.3f}",
                           "read_failures": stats.read_failures,
                           # control slots skipped because a cycle came over a period late
                           "dropped_slots": stats.dropped_slots,
                           "retries_recovered": stats.retries_recovered,
                           "aborted_moves": controller.state.aborted_moves,
                           "armed": controller.enabled,
                           # what the servo reports, not what the driver meant
                           "torque_enabled": {True: True, False: False, None: "unknown"}[
                               controller.torque_on],
                           "moving": controller.moving})
            values.update(stream_values(controller.state.stream, controller.state.last_stream))
            latency = sorted(controller.stream_latency)
            if latency:
                # a laser sample's stamp to the first setpoint on the wire that carries it
                values["stream_stamp_to_wire_p50_ms"] = \
                    f"{1e3 * latency[len(latency) // 2]:.3f}"
                values["stream_stamp_to_wire_p99_ms"] = \
                    f"{1e3 * latency[int(0.99 * (len(latency) - 1))]:.3f}"
            if controller.scheduling is not None:
                values["scheduling"] = controller.scheduling.text()
                if not controller.scheduling.granted and level == OK:
                    level, message = WARN, "active; real-time scheduling refused"
        return Status(level, message, values)
