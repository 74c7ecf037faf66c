"""``flm move``: command the hub from the venv, where ``ros2 service call`` does not exist. Arms
the hub on request (hub/enable), runs hub/move (the node's move.* parameters) or, given a target
and a duration, sends that move on hub/trajectory and reads the node's answer from its log
(/rosout: a topic has no reply), then waits for hub/moving to fall. Discovery stays on this host
unless opened, as in ``flm bringup``. ``--repeat N --pause S``: a lab's repeated trials, each
from the same start angle (a move back between them). A thin client: every check is the
server's."""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any

from flm_common import contract
from flm_common.cli_support import CliError
from flm_common.stamps import from_ns, seconds_to_ns

__all__ = ["DIAGNOSTICS_WAIT_S", "DISCOVERY_S", "MAX_REPEAT", "RESULT_MARGIN_NS", "move"]

#: a result on hub/result stamped this much before a request was sent is not its outcome: an
#: earlier one, latched, delivered late (the hub stamps with its clock, this client compares
#: with its own) [ns]
RESULT_MARGIN_NS = 500_000_000

#: hub_driver reports its status once a second
DIAGNOSTICS_WAIT_S = 1.5
#: how long to look for the bringup's services and topics (--discovery-timeout): DDS discovery
#: on a loaded host takes seconds, and is not the answer ``--timeout`` waits for [s]
DISCOVERY_S = 10.0
#: trials of one ``flm move --repeat``
MAX_REPEAT = 1000


def move(namespace: str, arm: bool, wait: bool, open_network: bool,
         timeout_s: float, target_deg: float | None = None,
         duration_s: float | None = None, repeat: int = 1, pause_s: float = 0.0,
         controller: bool = False, discovery_s: float = DISCOVERY_S) -> int:
    """``target_deg`` and ``duration_s`` (both or neither): that move on hub/trajectory.
    ``repeat`` trials, each from the same start: after each but the last, ``pause_s``, the
    move back to the angle the first started from (as long as the trial took), ``pause_s``.
    ``controller``: the moves are controlled (the hub's ``stream.enabled`` set, a running
    vibration_controller required), and each one's stream outcome is printed. ``discovery_s``:
    how long to look for each service and the hub's topics; ``timeout_s``: how long to wait for
    an answer, an outcome and the move's end."""
    if (target_deg is None) != (duration_s is None):
        raise CliError("give both --target-deg and --duration, or neither (hub/move then runs "
                       "the node's move.* parameters)")
    # only what a message cannot carry is refused here; the limits are the node's to check
    if duration_s is not None and not (math.isfinite(duration_s) and 0 < duration_s < 2**31):
        raise CliError(f"--duration must be a positive number of seconds, got {duration_s}")
    if target_deg is not None and not math.isfinite(target_deg):
        raise CliError(f"--target-deg must be a finite angle, got {target_deg}")
    if not 1 <= repeat <= MAX_REPEAT:
        raise CliError(f"--repeat must be 1 to {MAX_REPEAT}, got {repeat}")
    if not (math.isfinite(pause_s) and 0.0 <= pause_s <= 3600.0):
        raise CliError(f"--pause must be 0 to 3600 s, got {pause_s}")
    for option, seconds in (("--timeout", timeout_s), ("--discovery-timeout", discovery_s)):
        if not (math.isfinite(seconds) and 0.0 < seconds <= 3600.0):
            raise CliError(f"{option} must be more than 0 and at most 3600 s, got {seconds}")
    if repeat > 1 and not wait:
        raise CliError("--repeat waits for each move's end: drop --no-wait")
    from flm_bringup.bringup import network_environment

    env, warnings = network_environment(open_network)
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS"):
        if key in env:
            os.environ[key] = env[key]
        else:
            os.environ.pop(key, None)
    for warning in warnings:
        print(f"flm move: warning: {warning}", file=sys.stderr)
    import rclpy

    from flm_bringup.security_policy import OPERATOR, enclave_path, security_enabled

    secure = security_enabled(dict(os.environ))
    rclpy.init(args=["--ros-args", "--enclave", enclave_path(OPERATOR, namespace)] if secure
               else [])
    node = rclpy.create_node(OPERATOR, namespace="/" + namespace.strip("/"))
    try:
        hub = _Hub(node, timeout_s, discovery_s)
        if arm and not hub.enable():
            return 1
        if controller:
            hub.controlled()
        start = hub.angle_deg() if repeat > 1 else None
        for trial in range(1, repeat + 1):
            if repeat > 1:
                print(f"trial {trial}/{repeat}")
            accepted = hub.move() if target_deg is None else \
                hub.trajectory(target_deg, duration_s)  # type: ignore[arg-type]
            if not accepted:
                return 1
            if not wait:
                return 0
            if not hub.wait_done():
                return 1
            if controller and not hub.stream_outcome():
                return 1
            if trial == repeat:
                break
            # back in the time the trial was commanded to take (the node's answer says it;
            # hub/moving's arrivals jitter on a loaded host), else as long as it was seen
            took = duration_s or hub.commanded_s or hub.last_move_s()
            hub.pause(pause_s)
            assert start is not None
            print(f"back to {start:.3f} deg")
            if not hub.trajectory(start, took) or not hub.wait_done():
                return 1
            hub.pause(pause_s)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class _Hub:
    """The hub's node as ``flm move`` sees it: its services, hub/trajectory, each request's
    outcome on hub/result, hub/moving, its status on /diagnostics and joint_states."""

    def __init__(self, node: Any, timeout_s: float, discovery_s: float = DISCOVERY_S) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Bool
        from trajectory_msgs.msg import JointTrajectory

        from flm_common.ros_qos import qos_profile

        self.node = node
        self.timeout_s = timeout_s
        self.discovery_s = discovery_s
        self.moving: list[bool] = []
        self.servo: list[Any] = []
        self.angles: list[float] = []
        #: each request's outcome as hub/result gives it: (request, accepted, answer, stamp ns)
        self.results: list[tuple[str, bool, str, int]] = []
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.changed_at: list[float] = []  # when each of ``moving`` came [s, monotonic]

        def on_moving(msg: Bool) -> None:
            self.moving.append(bool(msg.data))
            self.changed_at.append(time.monotonic())

        node.create_subscription(Bool, contract.TOPIC_HUB_MOVING.name, on_moving, qos)
        # the hub node's own status (hub_driver's servo, or the twin's): hub/moving also
        # falls when a fault aborts a move
        node.create_subscription(
            DiagnosticArray, contract.TOPIC_DIAGNOSTICS.name,
            lambda m: self.servo.extend(s for s in m.status
                                        if s.name.endswith((": servo", ": twin"))),
            qos_profile(contract.TOPIC_DIAGNOSTICS))
        def on_result(msg: DiagnosticArray) -> None:
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            self.results.extend((status.name, status.level == DiagnosticStatus.OK,
                                 status.message, stamp) for status in msg.status)

        node.create_subscription(DiagnosticArray, contract.TOPIC_HUB_RESULT.name, on_result,
                                 qos_profile(contract.TOPIC_HUB_RESULT))
        self.trajectories = node.create_publisher(
            JointTrajectory, contract.TOPIC_HUB_TRAJECTORY.name,
            qos_profile(contract.TOPIC_HUB_TRAJECTORY))
        self.clients: dict[str, Any] = {}
        self.commanded_s: float | None = None  # the last accepted move's duration [s]

    def _call(self, srv_type: Any, name: str, request: Any) -> Any:
        if name not in self.clients:
            self.clients[name] = self.node.create_client(srv_type, name)
        return _call(self.node, self.clients[name], name, request, self.timeout_s,
                     self.discovery_s)

    def enable(self) -> bool:
        from std_srvs.srv import SetBool

        answer = self._call(SetBool, contract.SERVICE_HUB_ENABLE.name,
                            SetBool.Request(data=True))
        print(f"{contract.SERVICE_HUB_ENABLE.name}: {answer.message}")
        return bool(answer.success)

    def move(self) -> bool:
        from std_srvs.srv import Trigger

        self.moving.clear()
        self.changed_at.clear()
        name = contract.SERVICE_HUB_MOVE.name
        mark = self._mark()
        try:
            answer = self._call(Trigger, name, Trigger.Request())
        except NoAnswer as exc:
            # the server ran the request, but its answer can be lost on a loaded machine:
            # rmw_fastrtps drops a response when the server has not yet matched this client's
            # response reader ("client will not receive response", ros2/rmw_fastrtps#842). A
            # move is not asked again (it is not idempotent): hub/result tells what happened,
            # else hub/moving
            result = self._result_since(name, mark)
            if result is not None:
                print(f"{name}: no answer within {self.timeout_s:g} s; hub/result: {result[2]}")
                self.commanded_s = _commanded_s(result[2])
                return result[1]
            if True in self.moving:
                print(f"hub/move: no answer within {self.timeout_s:g} s, but hub/moving rose: "
                      "the move was accepted (its answer was lost on the way)")
                self.commanded_s = None
                return True
            raise CliError(f"{exc}, and hub/moving did not rise: no move started. An answer "
                           "can be lost while the service has not yet discovered this client "
                           "(a loaded machine); try again") from exc
        print(f"{name}: {answer.message}")
        self.commanded_s = _commanded_s(answer.message)
        return bool(answer.success)

    def controlled(self) -> None:
        """Make the hub's moves controlled: a vibration_controller must run beside it; the
        hub's ``stream.enabled`` is set (as ``ros2 param set`` does)."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        namespace = self.node.get_namespace().rstrip("/") or "/"

        def found() -> tuple[str | None, bool]:
            names = {name for name, ns in self.node.get_node_names_and_namespaces()
                     if ns.rstrip("/") == namespace.rstrip("/")}
            hub = next((n for n in contract.HUB_SERVERS if n in names), None)
            return hub, "vibration_controller" in names

        _until(self.node, lambda: all(found()), self.discovery_s)
        hub, controller = found()
        if hub is None:
            raise CliError(f"no hub_driver or twin in {namespace} after {self.discovery_s:g} s: "
                           "is `flm bringup` running in this namespace?")
        if not controller:
            raise CliError(f"no vibration_controller in {namespace}: start the bringup with "
                           "--controller GAINS (flm control design writes them)")
        request = SetParameters.Request(parameters=[Parameter(
            name="stream.enabled", value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                        bool_value=True))])
        answer = self._call(SetParameters, f"{hub}/set_parameters", request)
        result = answer.results[0]
        if not result.successful:
            raise CliError(f"{hub}: stream.enabled refused: {result.reason}")
        print(f"{hub}: stream.enabled true (controlled moves: the vibration_controller "
              "streams their setpoints)")
        self.stream_mark = self._mark()

    def stream_outcome(self) -> bool:
        """After a controlled move: wait for its controlled window's end and say how the
        stream went (from hub/result); False if the controller fell back."""
        name = contract.TOPIC_HUB_SETPOINT_STREAM.name
        mark = getattr(self, "stream_mark", self._mark())

        def events() -> list[str]:
            count, since = mark
            return [r[2] for r in self.results[count:] if r[0] == name and r[3] >= since]

        _until(self.node, lambda: any("over" in e or "fallback" in e for e in events()),
               self.timeout_s)
        found = events()
        self.stream_mark = self._mark()
        fallback = [e for e in found if "fallback" in e]
        for text in found:
            print(f"{name}: {text}")
        if not found:
            print(f"{name}: no word of the controlled move's end within {self.timeout_s:g} s")
            return False
        return not fallback

    def _mark(self) -> tuple[int, int]:
        """Where the results stand now: their count, and this clock's time less a margin (a
        result latched before it, delivered late, is older)."""
        return len(self.results), self.node.get_clock().now().nanoseconds - RESULT_MARGIN_NS

    def _result_since(self, name: str, mark: tuple[int, int]) -> tuple[str, bool, str, int] | None:
        """The first outcome of request ``name`` on hub/result after ``mark``, if any."""
        count, since = mark
        return next((r for r in self.results[count:] if r[0] == name and r[3] >= since), None)

    def angle_deg(self) -> float:
        """The hub's present angle, from joint_states (subscribed only for this: a 250 Hz
        stream this client would otherwise take all along)."""
        from sensor_msgs.msg import JointState

        from flm_common.ros_qos import qos_profile

        self.angles.clear()
        sub = self.node.create_subscription(
            JointState, contract.TOPIC_JOINT_STATES.name,
            lambda m: self.angles.extend(m.position[:1]), qos_profile(contract.TOPIC_JOINT_STATES))
        try:
            if not _until(self.node, lambda: bool(self.angles), self.timeout_s):
                raise CliError(f"no {contract.TOPIC_JOINT_STATES.name} within "
                               f"{self.timeout_s:g} s: the start angle of the repeats is not known")
            return math.degrees(self.angles[-1])
        finally:
            self.node.destroy_subscription(sub)

    def last_move_s(self) -> float:
        """How long the last move lasted, hub/moving true to false [s]."""
        rose = max(i for i, value in enumerate(self.moving) if value)
        return round(self.changed_at[-1] - self.changed_at[rose], 3)

    def pause(self, seconds: float) -> None:
        _until(self.node, lambda: False, seconds)

    def trajectory(self, target_deg: float, duration_s: float) -> bool:
        """Send the move on hub/trajectory once the hub's node listens; print its answer."""
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        node = self.node
        where = f"{node.get_namespace().rstrip('/')}/{contract.TOPIC_HUB_TRAJECTORY.name}"

        def hub_found(endpoints: list[Any]) -> bool:
            return any(info.node_name in contract.HUB_SERVERS for info in endpoints)

        results = f"{node.get_namespace().rstrip('/')}/{contract.TOPIC_HUB_RESULT.name}"

        def hub_ready() -> bool:
            # the hub's node takes the trajectory (the recorder subscribes too: it records
            # commands) and its outcome reaches us
            return (self.trajectories.get_subscription_count() > 0
                    and hub_found(node.get_subscriptions_info_by_topic(where))
                    and hub_found(node.get_publishers_info_by_topic(results)))

        if not _until(node, hub_ready, self.discovery_s):
            raise CliError(f"nobody serves {where} after {self.discovery_s:g} s: is `flm "
                           "bringup` running in this namespace, with the same ROS_DOMAIN_ID?")
        sec, nanosec = from_ns(seconds_to_ns(duration_s))
        point = JointTrajectoryPoint(positions=[math.radians(target_deg)],
                                     time_from_start=Duration(sec=sec, nanosec=nanosec))
        self.moving.clear()
        self.changed_at.clear()
        name = contract.TOPIC_HUB_TRAJECTORY.name
        mark = self._mark()
        self.trajectories.publish(JointTrajectory(joint_names=[contract.JOINT_NAME],
                                                  points=[point]))
        if not _until(node, lambda: self._result_since(name, mark) is not None,
                      self.timeout_s):
            raise CliError(f"{where}: no outcome on {results} within {self.timeout_s:g} s")
        _, accepted, answer, _ = self._result_since(name, mark)  # type: ignore[misc]
        print(f"{name}: {answer}")
        self.commanded_s = _commanded_s(answer)
        return accepted

    def wait_done(self) -> bool:
        """Until hub/moving falls and the hub reports its status: True if the move is done,
        False (said) if it ended in a fault or its end is not confirmed."""
        from diagnostic_msgs.msg import DiagnosticStatus

        if not _until(self.node, lambda: True in self.moving and self.moving[-1] is False,
                      self.timeout_s):
            raise CliError(f"hub/moving did not fall within {self.timeout_s:g} s")
        self.servo.clear()
        _until(self.node, lambda: bool(self.servo), DIAGNOSTICS_WAIT_S)
        if not self.servo:
            # no status since: a hub busy recovering from a fault, not a move known done
            print(f"hub/moving: false, but the hub sent no status for {DIAGNOSTICS_WAIT_S:g} s "
                  "after it: the move's end is not confirmed")
            return False
        if self.servo[-1].level >= DiagnosticStatus.ERROR:
            print(f"hub/moving: false, but the move ended in a fault: {self.servo[-1].message}")
            return False
        print("hub/moving: false (the move is done)")
        return True


def _commanded_s(answer: str) -> float | None:
    """The (unshaped) 3-4-5 move's duration in an "accepted: ..." answer (move_validation's
    command_result words it), or None."""
    import re

    found = re.search(r"the ([0-9.eE+-]+) s 3-4-5 move", answer) or \
        re.search(r"^accepted: .* in ([0-9.eE+-]+) s", answer)
    return float(found.group(1)) if found else None


def _until(node: Any, done: Any, timeout_s: float) -> bool:
    import rclpy

    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


class NoAnswer(CliError):
    """A service that was found did not answer within the timeout."""


def _call(node: Any, client: Any, name: str, request: Any, timeout_s: float,
          discovery_s: float) -> Any:
    """The answer of service ``name``; CliError when none is found within ``discovery_s``
    (--discovery-timeout), NoAnswer when it does not answer within ``timeout_s`` (--timeout)."""
    where = f"{node.get_namespace().rstrip('/')}/{name}"
    if not client.wait_for_service(timeout_sec=discovery_s):
        raise CliError(f"no {where} service after {discovery_s:g} s: is `flm bringup` running in "
                       "this namespace, with the same ROS_DOMAIN_ID?")
    future = client.call_async(request)
    if not _until(node, future.done, timeout_s):
        raise NoAnswer(f"{where} did not answer within {timeout_s:g} s")
    return future.result()
