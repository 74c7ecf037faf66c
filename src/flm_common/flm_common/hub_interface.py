"""The hub's command interface on a node, one for hub_driver and the twin: the hub/trajectory
subscription and the four hub services with the contract's names and QoS, the rate limit in
front of them (move_validation.CommandGate), and one log line per command: accepted, with its
parameters, or refused, with why. The node supplies what each command does (:class:`HubCore`);
every check and every answer is shared, so both nodes answer alike."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from flm_common import contract
from flm_common.diagnostics import publish_guarded
from flm_common.input_shaper import ShaperSpec
from flm_common.move_validation import (
    NOT_MOVING,
    STOPPED,
    CommandGate,
    HubMove,
    MoveLimits,
    MoveRejected,
    TrajectoryPoint,
    command_result,
    shaper_from_parameters,
    validate_trajectory,
)
from flm_common.ros_qos import qos_profile
from flm_common.setpoint_stream import StreamedSetpoint
from flm_common.stamps import to_s

__all__ = ["MAX_TRAJECTORY_BYTES", "SERVICE_QUEUE", "HubCore", "HubInterface"]

#: the largest hub/trajectory taken apart [bytes]: one point with its names is ~100 bytes; a
#: bigger message is refused by its size, before rclpy converts it (10^6 points took 11 s of
#: the executor and stalled the control loop)
MAX_TRAJECTORY_BYTES = 64 * 1024
#: the hub services' request queue: a burst of calls (1,000 at once) is held and each answered,
#: where rmw's default depth of 10 lost all but a few
SERVICE_QUEUE = 1024


class HubCore(Protocol):
    """What a node does for each command; a refusal raises MoveRejected with its message."""

    def hub_move(self, target: float, duration: float, shaper: ShaperSpec | None = None,
                 controlled: bool = False) -> HubMove:
        """Start a move from the held angle (MoveRejected says why not); ``controlled``: it
        takes hub/setpoint_stream's setpoints."""

    def hub_stream(self, setpoint: StreamedSetpoint) -> str | None:
        """A setpoint from hub/setpoint_stream: None when taken, else why not
        (flm_common.setpoint_stream.REFUSALS)."""

    def hub_model_modes(self, target: float,
                        duration: float) -> Sequence[tuple[float, float]] | None:
        """The modes (Hz, damping ratio) a shaper of a move to ``target`` [rad] in ``duration``
        [s] cancels by the node's model of the link, for move.shaper_hz 0; None: the node has no
        model (hub_driver)."""
        ...

    def hub_trajectory_start(self) -> tuple[float, MoveLimits, bool]:
        """The angle a trajectory's move starts from, the limits, and whether a move runs."""
        ...

    def hub_enable(self, on: bool) -> str:
        """Arm (torque on) or disarm; the answer."""

    def hub_stop(self) -> bool:
        """Stop a running move; True if one ran."""

    def hub_reboot(self) -> str:
        """Reboot the servo (clears a fault); the answer."""


class _Points(Sequence[TrajectoryPoint]):
    """A message's points, converted only when looked at: a huge trajectory is refused by its
    length without being copied."""

    def __init__(self, points: Sequence[Any]) -> None:
        self._points = points

    def __len__(self) -> int:
        return len(self._points)

    def __getitem__(self, i: Any) -> Any:
        p = self._points[i]
        return TrajectoryPoint(p.positions,
                               to_s(p.time_from_start))


def _streamed(msg: JointTrajectory) -> StreamedSetpoint | None:
    """A hub/setpoint_stream message as a setpoint, None if it is not one (the contract: the
    hub's joint, one point with one position, velocity and acceleration)."""
    if list(msg.joint_names) != [contract.JOINT_NAME] or len(msg.points) != 1:
        return None
    p = msg.points[0]
    if len(p.positions) != 1 or len(p.velocities) != 1 or len(p.accelerations) != 1:
        return None
    return StreamedSetpoint(to_s(p.time_from_start), float(p.positions[0]),
                            float(p.velocities[0]), float(p.accelerations[0]),
                            msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)


class HubInterface:
    """hub/trajectory and the hub services on a node, rate-limited, logged and answered on
    hub/result, over a :class:`HubCore` (hub_driver or the twin)."""

    def __init__(self, node: Node, core: HubCore, min_interval_s: float) -> None:
        self.node = node
        self.core = core
        self.gate = CommandGate(min_interval_s)
        #: hub/trajectory messages refused by their size, unread
        self.refused_by_size = 0
        node.create_subscription(JointTrajectory, contract.TOPIC_HUB_TRAJECTORY.name,
                                 self._on_trajectory_bytes,
                                 qos_profile(contract.TOPIC_HUB_TRAJECTORY), raw=True)
        #: hub/setpoint_stream: setpoints taken, and refused by reason (for /diagnostics)
        self.stream_taken = 0
        self.stream_refused: dict[str, int] = {}
        node.create_subscription(JointTrajectory, contract.TOPIC_HUB_SETPOINT_STREAM.name,
                                 self._on_stream_bytes,
                                 qos_profile(contract.TOPIC_HUB_SETPOINT_STREAM), raw=True)
        queue = QoSProfile(depth=SERVICE_QUEUE)
        node.create_service(Trigger, contract.SERVICE_HUB_MOVE.name, self._on_move,
                            qos_profile=queue)
        node.create_service(SetBool, contract.SERVICE_HUB_ENABLE.name, self._on_enable,
                            qos_profile=queue)
        # hub/stop in a group of its own: a multi-threaded executor serves it while another
        # callback runs (hub_driver and the twin spin an EventsExecutor, one thread, where
        # no callback before it takes long)
        node.create_service(Trigger, contract.SERVICE_HUB_STOP.name, self._on_stop,
                            qos_profile=queue, callback_group=MutuallyExclusiveCallbackGroup())
        node.create_service(Trigger, contract.SERVICE_HUB_REBOOT.name, self._on_reboot,
                            qos_profile=queue)
        self.results = node.create_publisher(DiagnosticArray, contract.TOPIC_HUB_RESULT.name,
                                             qos_profile(contract.TOPIC_HUB_RESULT))

    def log(self, source: str, ok: bool, text: str) -> None:
        """A request's outcome: in the node's log, and on hub/result (structured, for a client
        that lost the service's answer or sent hub/trajectory, which has none)."""
        # one call site per severity: rclpy refuses a site whose severity changes
        if ok:
            self.node.get_logger().info(f"{source}: {text}")
        else:
            self.node.get_logger().warning(f"{source}: {text}")
        result = DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN, name=source,
            message=text, hardware_id=self.node.get_name())])
        result.header.stamp = self.node.get_clock().now().to_msg()
        publish_guarded(self.node, self.results, result)

    def shaper(self, target: float, duration: float) -> ShaperSpec | None:
        """The shaper of the move.shaper* parameters for a move to ``target`` in ``duration``
        (raises MoveRejected)."""
        get = self.node.get_parameter
        return shaper_from_parameters(str(get("move.shaper").value),
                                      float(get("move.shaper_hz").value),
                                      float(get("move.shaper_zeta").value),
                                      lambda: self.core.hub_model_modes(target, duration),
                                      list(get("move.shaper_more_hz").value),
                                      list(get("move.shaper_more_zeta").value))

    def move(self, target: float, duration: float, source: str,
             shaped: bool = False) -> tuple[bool, str]:
        """A move from hub/move, hub/trajectory or the node itself, rate-limited and logged;
        ``shaped``: with the move.shaper* parameters' shaper (hub/move and the twin's
        autostart move; a hub/trajectory runs the curve its point gives)."""
        def run() -> HubMove:
            self.gate.admit("motion", source)
            shaper = self.shaper(target, duration) if shaped else None
            controlled = bool(self.node.get_parameter("stream.enabled").value)
            return self.core.hub_move(target, duration, shaper, controlled)

        ok, text = command_result(run)
        self.log(source, ok, text)
        return ok, text

    def _answer(self, source: str, kind: str | None, fn: Any) -> tuple[bool, str]:
        try:
            if kind is not None:
                self.gate.admit(kind, source)
            ok, text = True, fn()
        except MoveRejected as exc:
            ok, text = False, str(exc)
        self.log(source, ok, text)
        return ok, text

    def _on_move(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        target = math.radians(self.node.get_parameter("move.target_deg").value)
        duration = float(self.node.get_parameter("move.duration_s").value)
        response.success, response.message = self.move(
            target, duration, contract.SERVICE_HUB_MOVE.name, shaped=True)
        return response

    def _on_stream_bytes(self, data: bytes) -> None:
        reason: str | None
        try:
            setpoint = None
            if len(data) <= MAX_TRAJECTORY_BYTES:
                setpoint = _streamed(deserialize_message(data, JointTrajectory))
        except Exception:
            setpoint = None
        reason = "malformed" if setpoint is None else self.core.hub_stream(setpoint)
        if reason is None:
            self.stream_taken += 1
            return
        self.stream_refused[reason] = self.stream_refused.get(reason, 0) + 1
        # 500 a second would flood the log: once a second, with the counts so far
        self.node.get_logger().warning(
            f"{contract.TOPIC_HUB_SETPOINT_STREAM.name}: setpoint refused ({reason}); refused "
            f"so far: {self.stream_refused}", throttle_duration_sec=1.0)

    def _on_trajectory_bytes(self, data: bytes) -> None:
        if len(data) > MAX_TRAJECTORY_BYTES:
            self.refused_by_size += 1
            self.log(contract.TOPIC_HUB_TRAJECTORY.name, False,
                     f"rejected: a trajectory of {len(data)} bytes (more than "
                     f"{MAX_TRAJECTORY_BYTES}); send one point")
            return
        self._on_trajectory(deserialize_message(data, JointTrajectory))

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        source = contract.TOPIC_HUB_TRAJECTORY.name
        try:
            start, limits, moving = self.core.hub_trajectory_start()
            move = validate_trajectory(msg.joint_names, _Points(msg.points), start, limits,
                                       moving)
        except MoveRejected as exc:
            self.log(source, False, str(exc))
            return
        self.move(move.target, move.duration, source)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        on = bool(request.data)
        response.success, response.message = self._answer(
            f"{contract.SERVICE_HUB_ENABLE.name} {str(on).lower()}", "enable",
            lambda: self.core.hub_enable(on))
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        response.success, response.message = self._answer(
            contract.SERVICE_HUB_STOP.name, None,
            lambda: STOPPED if self.core.hub_stop() else NOT_MOVING)
        return response

    def _on_reboot(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        response.success, response.message = self._answer(
            contract.SERVICE_HUB_REBOOT.name, "reboot", self.core.hub_reboot)
        return response
