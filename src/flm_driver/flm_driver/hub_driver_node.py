"""`hub_driver`: the H54 servo of the rig as a lifecycle node on the contract (docs/contract.md).

The node maps parameters (flm_driver.hub_parameters) onto the bus (flm_driver.hub_bus) and the
control loop (flm_driver.hub_control), and the loop's samples onto topics. Lifecycle:
configure opens the port, identifies and configures the servo and checks the limits against
the servo's own; activate holds the present position, then turns torque on and starts the loop;
deactivate stops it, lowers the trigger and (by default) turns torque off; cleanup and shutdown
release the port. With ``autostart`` (default) it configures and activates itself.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from flm_common import contract
from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.device_node import DeviceNode
from flm_common.diagnostics import publish_guarded, publish_status
from flm_common.hub_interface import HubInterface
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import HubMove, MoveLimits
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import ParameterError
from flm_common.realtime import Scheduling
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.setpoint_stream import StreamedSetpoint
from flm_common.stamps import from_ns
from flm_common.thread_timing import prompt_thread_switching
from flm_driver.errors import SupervisorError
from flm_driver.hub_control import Sample
from flm_driver.hub_parameters import HUB_DRIVER, hub_driver_settings
from flm_driver.hub_supervisor import HubSupervisor

__all__ = ["HubDriverNode", "main"]


class HubDriverNode(DeviceNode):
    """The ``hub_driver`` lifecycle node: parameters onto the supervisor and its loop, samples onto
    joint_states, hub/reference and hub/moving, the hub services, /diagnostics."""

    def __init__(self, clock: Clock = SYSTEM_CLOCK, **kwargs: Any) -> None:
        """``clock`` paces the control loop and stamps its samples (tests pass a simulated
        one); ``kwargs`` go to rclpy's LifecycleNode (tests pass ``parameter_overrides``)."""
        super().__init__("hub_driver", **kwargs)
        self.clock = clock
        raw = declare_parameters(self, HUB_DRIVER)
        try:
            self.settings = hub_driver_settings(raw)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        self.supervisor = HubSupervisor(self.settings, clock, self._publish_sample,
                                        self._on_event)
        self._moving_published: bool | None = None
        self._pub_lock = threading.Lock()
        # /diagnostics reports an unconfigured driver too: an ordinary publisher
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self._scheduling_reported: Scheduling | None = None
        self.hub = HubInterface(self, self, self.settings.commands_min_interval_s)
        self.create_timer(1.0, self._on_second)
        if self.settings.autostart and not self._start():
            # a servo powered later, or a busy bus at start: keep trying, as after a loss
            self.supervisor.lost = True
            self.supervisor.lost_reason = self.supervisor.lost_reason or "no servo at start"

    @property
    def last_error(self) -> str:
        """The last error the supervisor logged."""
        return self.supervisor.last_error

    def _start(self) -> bool:
        """configure and activate (autostart): True when active. A reply lost while activating
        (a busy bus) must not leave the node inactive for good: it goes back to unconfigured,
        to be tried again as after a loss."""
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            return False
        if self.trigger_activate() == TransitionCallbackReturn.SUCCESS:
            return True
        self.supervisor.start_failed()
        self.trigger_cleanup()
        return False

    # -- lifecycle: DeviceNode's hooks -------------------------------------------------------
    def configure_device(self) -> bool:
        """Make the lifecycle publishers, open and configure the servo."""
        self.joint_pub = self.data_publisher(JointState, contract.TOPIC_JOINT_STATES.name,
                                             qos_profile(contract.TOPIC_JOINT_STATES))
        self.reference_pub = self.data_publisher(JointState, contract.TOPIC_HUB_REFERENCE.name,
                                                 qos_profile(contract.TOPIC_HUB_REFERENCE))
        self.moving_pub = self.data_publisher(Bool, contract.TOPIC_HUB_MOVING.name,
                                              qos_profile(contract.TOPIC_HUB_MOVING))
        self._moving_published = None
        try:
            self.get_logger().info(self.supervisor.configure())
        except SupervisorError as exc:
            self.get_logger().error(str(exc))
            return False
        return True

    def activate_device(self) -> bool:
        # the control thread, woken for its cycle, must not wait 5 ms for the executor's GIL
        """Start the control loop, disarmed."""
        prompt_thread_switching()
        try:
            text = self.supervisor.activate()
        except SupervisorError as exc:
            self.get_logger().error(str(exc))
            return False
        self._publish_moving(False)
        self.get_logger().info(text)
        return True

    def deactivate_device(self) -> None:
        """Stop the loop and leave the servo safe."""
        self.supervisor.stop_loop()
        self._publish_moving(False)

    def release(self) -> None:
        """Release the bus."""
        self.supervisor.release()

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
        publish_guarded(self, self.joint_pub, msg)
        if sample.reference is not None:
            ref = JointState()
            ref.header.stamp.sec, ref.header.stamp.nanosec = from_ns(
                self.clock.stamp_ns(sample.setpoint_t))
            ref.name = [contract.JOINT_NAME]
            ref.position, ref.velocity, ref.effort = ([x] for x in sample.reference)
            publish_guarded(self, self.reference_pub, ref)
        # true from the first setpoint to the last, like the trigger it was sent with; never
        # again once a fault has ended the move (a cycle's sample may follow its event)
        controller = self.supervisor.controller
        fault = controller is not None and controller.fault is not None
        self._publish_moving(sample.moving and sample.trigger and not fault)

    def _publish_moving(self, moving: bool) -> None:
        with self._pub_lock:
            if moving == self._moving_published:
                return
            self._moving_published = moving
        publish_guarded(self, self.moving_pub, Bool(data=moving))

    def _on_event(self, level: str, text: str) -> None:
        if level == "error":  # one call site per severity (rclpy insists)
            self.supervisor.last_error = text
            self.get_logger().error(text)
        elif level == "debug":
            self.get_logger().debug(text)
            return
        else:
            self.get_logger().warning(text)
        if text.startswith(("controller fallback", "controlled move")):
            # the stream's events go in the bag (hub/result), and end no move
            self.hub.log(contract.TOPIC_HUB_SETPOINT_STREAM.name, False, text)
            return
        if self.supervisor.controller is not None:
            self._publish_moving(False)

    # -- commands: HubCore (flm_common.hub_interface checks and answers) ----------------------
    def hub_move(self, target: float, duration: float, shaper: ShaperSpec | None = None,
                 controlled: bool = False) -> HubMove:
        """hub/move: the supervisor's move."""
        return self.supervisor.move(self.lifecycle_state(), target, duration, shaper,
                                    controlled)

    def hub_stream(self, setpoint: StreamedSetpoint) -> str | None:
        """hub/setpoint_stream: into the loop (never to the bus unless its rules take it)."""
        return self.supervisor.stream(self.lifecycle_state(), setpoint)

    def hub_model_modes(self, target: float,
                        duration: float) -> Sequence[tuple[float, float]] | None:
        """No model of the link here: None (a shaper's modes come by parameter)."""
        return None

    def hub_trajectory_start(self) -> tuple[float, MoveLimits, bool]:
        """The held angle, the limits and whether a move runs, for hub/trajectory."""
        controller = self.supervisor.active_controller(self.lifecycle_state())
        return controller.hold, controller.limits, controller.moving

    def hub_enable(self, on: bool) -> str:
        """hub/enable: arm or disarm."""
        return self.supervisor.enable(self.lifecycle_state(), on)

    def hub_stop(self) -> bool:
        """hub/stop."""
        return self.supervisor.stop()

    def hub_reboot(self) -> str:
        """hub/reboot; hub/moving false at once."""
        try:
            return self.supervisor.reboot()
        finally:
            # a reboot ends any move and lowers the trigger: hub/moving says so at once
            self._publish_moving(False)

    # -- once a second: health, and recovery after a lost adapter ----------------------------
    def _on_second(self) -> None:
        supervisor = self.supervisor
        if supervisor.loop_died(self.lifecycle_state()):
            # the loop ended on a dead bus: release the port; configure reopens it
            self.trigger_deactivate()
            self.trigger_cleanup()
        # active is not armed: activating by itself cannot move the arm
        if supervisor.retry_due(self.lifecycle_state()) and self._start():
            self.get_logger().info("the servo answers again: active, disarmed; call "
                                   "hub/enable to arm")
        supervisor.poll_health()
        self._report_scheduling()
        status = supervisor.status(self.lifecycle_state())
        status.values.update({"stream_setpoints_taken": self.hub.stream_taken,
                              "stream_setpoints_refused": sum(self.hub.stream_refused.values())})
        publish_status(self, self.diagnostics, "servo", "H54", status)

    def _report_scheduling(self) -> None:
        """Once per start of the control loop: the scheduling its thread runs with."""
        controller = self.supervisor.controller
        scheduling = controller.scheduling if controller is not None else None
        if scheduling is None or scheduling is self._scheduling_reported:
            return
        self._scheduling_reported = scheduling
        if scheduling.granted:
            self.get_logger().info(f"control loop: {scheduling.text()}")
        else:
            self.get_logger().warning(f"control loop: {scheduling.text()}")


def main(args: list[str] | None = None) -> int:
    """Run hub_driver; the exit status."""
    # events, not a wait set: a vibration controller's 500 Hz hub/setpoint_stream is taken
    # as it comes (a 2-thread MultiThreadedExecutor fell behind it beside the rig's real-time
    # threads: setpoints 15-30 ms late, refused as stale, and the controlled move fell back in
    # 4 of 9 moves on the emulated rig, none of 4 with this one). hub/stop then waits for the
    # callback before it, and none holds it up: a trajectory is refused by its size unread,
    # the services validate and answer, and arming during a move changes nothing
    return run_node(HubDriverNode, args,
                    usage=parameter_usage("hub_driver", __doc__, HUB_DRIVER),
                    executor=EventsExecutor)


if __name__ == "__main__":
    raise SystemExit(main())
