"""``flm move``: command the hub from the venv, where ``ros2 service call`` does not exist. Arms
the hub on request (hub/enable), runs hub/move (the node's move.* parameters) or, given a target
and a duration, sends that move on hub/trajectory and reads the node's answer from its log
(/rosout: a topic has no reply), then waits for hub/moving to fall. Discovery stays on this host
unless opened, as in ``flm bringup``. A thin client: every check is the server's."""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any

from flm_common.cli_support import CliError
from flm_common.stamps import from_ns, seconds_to_ns

from flm_common import contract

__all__ = ["DIAGNOSTICS_WAIT_S", "move"]

#: hub_driver reports its status once a second
DIAGNOSTICS_WAIT_S = 1.5


def move(namespace: str, arm: bool, wait: bool, open_network: bool,
         timeout_s: float, target_deg: float | None = None,
         duration_s: float | None = None) -> int:
    """``target_deg`` and ``duration_s`` (both or neither): that move on hub/trajectory."""
    if (target_deg is None) != (duration_s is None):
        raise CliError("give both --target-deg and --duration, or neither (hub/move then runs "
                       "the node's move.* parameters)")
    # only what a message cannot carry is refused here; the limits are the node's to check
    if duration_s is not None and not (math.isfinite(duration_s) and 0 < duration_s < 2**31):
        raise CliError(f"--duration must be a positive number of seconds, got {duration_s}")
    if target_deg is not None and not math.isfinite(target_deg):
        raise CliError(f"--target-deg must be a finite angle, got {target_deg}")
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
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from flm_common.ros_qos import qos_profile
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool, Trigger

    from flm_bringup.security_policy import OPERATOR, enclave_path, security_enabled

    secure = security_enabled(dict(os.environ))
    rclpy.init(args=["--ros-args", "--enclave", enclave_path(OPERATOR, namespace)] if secure
               else [])
    node = rclpy.create_node(OPERATOR, namespace="/" + namespace.strip("/"))
    moving: list[bool] = []
    try:
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        def on_moving(msg: Bool) -> None:
            moving.append(bool(msg.data))

        node.create_subscription(Bool, contract.TOPIC_HUB_MOVING.name, on_moving, qos)
        # the hub's status after the move: hub/moving also falls when a fault aborts it
        servo: list[Any] = []

        def on_diagnostics(msg: DiagnosticArray) -> None:
            # the hub node's own status: hub_driver's servo, or the twin's
            servo.extend(s for s in msg.status if s.name.endswith((": servo", ": twin")))

        node.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS.name,
                                 on_diagnostics, qos_profile(contract.TOPIC_DIAGNOSTICS))
        if arm:
            answer = _call(node, SetBool, "hub/enable", SetBool.Request(data=True), timeout_s)
            print(f"hub/enable: {answer.message}")
            if not answer.success:
                return 1
        if target_deg is None:
            answer = _call(node, Trigger, "hub/move", Trigger.Request(), timeout_s)
            print(f"hub/move: {answer.message}")
            if not answer.success:
                return 1
        elif not _trajectory(node, target_deg, duration_s, timeout_s):  # type: ignore[arg-type]
            return 1
        if wait:
            if not _until(node, lambda: True in moving and moving[-1] is False, timeout_s):
                raise CliError(f"hub/moving did not fall within {timeout_s:g} s")
            servo.clear()
            _until(node, lambda: bool(servo), DIAGNOSTICS_WAIT_S)
            if not servo:
                # no status since: a hub busy recovering from a fault, not a move known done
                print(f"hub/moving: false, but the hub sent no status for "
                      f"{DIAGNOSTICS_WAIT_S:g} s after it: the move's end is not confirmed")
                return 1
            if servo[-1].level >= DiagnosticStatus.ERROR:
                print(f"hub/moving: false, but the move ended in a fault: {servo[-1].message}")
                return 1
            print("hub/moving: false (the move is done)")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _trajectory(node: Any, target_deg: float, duration_s: float, timeout_s: float) -> bool:
    """Send the move on hub/trajectory once the hub's node listens; print its answer."""
    from builtin_interfaces.msg import Duration
    from flm_common.ros_qos import qos_profile
    from rcl_interfaces.msg import Log
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    topic = contract.TOPIC_HUB_TRAJECTORY.name
    answers: list[str] = []
    prefix = f"{topic}: "
    node.create_subscription(
        Log, "/rosout", lambda m: answers.extend(
            [m.msg[len(prefix):]] if m.msg.startswith(prefix) and
            m.name.rsplit(".", 1)[-1] in contract.HUB_SERVERS else []),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    pub = node.create_publisher(JointTrajectory, topic, qos_profile(contract.TOPIC_HUB_TRAJECTORY))
    where = f"{node.get_namespace().rstrip('/')}/{topic}"

    def hub_found(endpoints: list[Any]) -> bool:
        return any(info.node_name in contract.HUB_SERVERS for info in endpoints)

    def hub_ready() -> bool:
        # the hub's node takes the trajectory (the recorder subscribes too: it records
        # commands) and its log reaches us
        return (pub.get_subscription_count() > 0
                and hub_found(node.get_subscriptions_info_by_topic(where))
                and hub_found(node.get_publishers_info_by_topic("/rosout")))

    if not _until(node, hub_ready, timeout_s):
        raise CliError(f"nobody serves {where} after {timeout_s:g} s: is `flm bringup` running "
                       "in this namespace, with the same ROS_DOMAIN_ID?")
    sec, nanosec = from_ns(seconds_to_ns(duration_s))
    point = JointTrajectoryPoint(positions=[math.radians(target_deg)],
                                 time_from_start=Duration(sec=sec, nanosec=nanosec))
    pub.publish(JointTrajectory(joint_names=[contract.JOINT_NAME], points=[point]))
    if not _until(node, lambda: bool(answers), timeout_s):
        raise CliError(f"{where}: no answer in the node's log within {timeout_s:g} s")
    print(f"{topic}: {answers[0]}")
    return answers[0].startswith("accepted")


def _until(node: Any, done: Any, timeout_s: float) -> bool:
    import rclpy

    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def _call(node: Any, srv_type: Any, name: str, request: Any, timeout_s: float) -> Any:
    client = node.create_client(srv_type, name)
    where = f"{node.get_namespace().rstrip('/')}/{name}"
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise CliError(f"no {where} service after {timeout_s:g} s: is `flm bringup` running in "
                       "this namespace, with the same ROS_DOMAIN_ID?")
    future = client.call_async(request)
    if not _until(node, future.done, timeout_s):
        raise CliError(f"{where} did not answer within {timeout_s:g} s")
    return future.result()
