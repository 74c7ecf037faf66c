"""The twin's samples as ROS messages, for the live node and the bag writer alike: one code
path, so a bag from `flm simulate --bag` holds exactly what the node publishes."""

from __future__ import annotations

from collections.abc import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState, Range, TimeReference
from std_msgs.msg import Bool
from visualization_msgs.msg import Marker

from flm_driver import contract
from flm_sim.twin_core import Chunk

#: (simulated time [s], topic, message), in time order within a chunk.
Stamped = tuple[float, str, object]


def stamp(epoch_ns: int, t: float) -> Time:
    ns = epoch_ns + round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _joint(epoch_ns: int, t: float, names: Sequence[str], position: Sequence[float],
           velocity: Sequence[float], effort: Sequence[float]) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp(epoch_ns, t)
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg


def _range(epoch_ns: int, t: float, frame: str, value: float) -> Range:
    msg = Range()
    msg.header.stamp = stamp(epoch_ns, t)
    msg.header.frame_id = frame
    msg.radiation_type = Range.INFRARED
    msg.field_of_view = contract.RANGE_FIELD_OF_VIEW_RAD
    msg.min_range = contract.LASER_MIN_RANGE_M
    msg.max_range = contract.LASER_MAX_RANGE_M
    msg.range = float(value)
    return msg


def moving(t: float, state: bool) -> Stamped:
    return (t, contract.TOPIC_HUB_MOVING.name, Bool(data=state))


def initial_messages() -> list[Stamped]:
    """What the twin publishes as it starts: the hub is not moving."""
    return [moving(0.0, False)]


def chunk_messages(chunk: Chunk, epoch_ns: int, cable_names: Sequence[str]) -> list[Stamped]:
    out: list[Stamped] = []
    joint = contract.JOINT_NAME
    for t, (angle, rate, torque) in zip(chunk.joint_t, chunk.joint, strict=True):
        out.append((t, contract.TOPIC_JOINT_STATES.name,
                    _joint(epoch_ns, t, [joint], [angle], [rate], [torque])))
    for t, (angle, rate, accel) in zip(chunk.reference_t, chunk.reference, strict=True):
        out.append((t, contract.TOPIC_HUB_REFERENCE.name,
                    _joint(epoch_ns, t, [joint], [angle], [rate], [accel])))
    if cable_names:
        for t, tensions in zip(chunk.joint_t, chunk.tensions, strict=True):
            out.append((t, contract.TOPIC_TWIN_TENSIONS.name,
                        _joint(epoch_ns, t, cable_names, [], [], tensions)))
    for t, (tip, mid) in zip(chunk.laser_t, chunk.laser, strict=True):
        out.append((t, contract.TOPIC_LASER_TIP.name,
                    _range(epoch_ns, t, contract.FRAME_LASER_TIP.name, tip)))
        out.append((t, contract.TOPIC_LASER_MID.name,
                    _range(epoch_ns, t, contract.FRAME_LASER_MID.name, mid)))
    for t, rising in chunk.trigger:
        msg = TimeReference()
        msg.header.stamp = stamp(epoch_ns, t)
        msg.time_ref = stamp(epoch_ns, t)
        msg.source = contract.TRIGGER_RISING if rising else contract.TRIGGER_FALLING
        out.append((t, contract.TOPIC_TRIGGER.name, msg))
    for t, state in chunk.moving:
        out.append(moving(t, state))
    for t, curve in zip(chunk.curve_t, chunk.curves, strict=True):
        out.append((t, contract.TOPIC_TWIN_CURVE.name, _curve(epoch_ns, t, curve)))
    out.sort(key=lambda item: item[0])
    return out


def _curve(epoch_ns: int, t: float, joints: Sequence[Sequence[float]]) -> Marker:
    msg = Marker()
    msg.header.stamp = stamp(epoch_ns, t)
    msg.header.frame_id = contract.FRAME_HUB.name
    msg.ns = "deflection"
    msg.id = 0
    msg.type = Marker.LINE_STRIP
    msg.action = Marker.ADD
    msg.pose.orientation.w = 1.0
    msg.scale.x = 0.002
    msg.color.r, msg.color.g, msg.color.b, msg.color.a = 0.9, 0.4, 0.1, 1.0
    msg.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in joints]
    return msg

