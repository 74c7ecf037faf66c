"""The twin's samples as serialized ROS messages, for the live node (which publishes the bytes)
and the bag writer (which stores them) alike: one code path, so a bag from `flm simulate --bag`
holds exactly what the node publishes. The high-rate messages (lasers, joint states, reference,
tensions) are filled into templates serialized once by rclpy (flm_common.cdr_template); the rare
ones are serialized by rclpy each time."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import serialize_message
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool

from flm_common import contract
from flm_common.arrays import FloatArray
from flm_common.message_templates import (
    encode_cables,
    encode_curves,
    encode_joint_states,
    encode_ranges,
)
from flm_common.stamps import from_ns, seconds_to_ns
from flm_sim.twin.core import Chunk

__all__ = ["Stamped", "chunk_messages", "initial_messages", "moving", "result_message", "stamp"]

#: (simulated time [s], topic, serialized message), in time order within a chunk.
Stamped = tuple[float, str, bytes]


def stamp(epoch_ns: int, t: float) -> Time:
    """The Time of simulation time ``t`` on the run's epoch."""
    sec, nanosec = from_ns(epoch_ns + seconds_to_ns(t))
    return Time(sec=sec, nanosec=nanosec)


def _stamps_ns(epoch_ns: int, t: FloatArray) -> npt.NDArray[np.int64]:
    return epoch_ns + np.round(np.asarray(t) * 1e9).astype(np.int64)


def _encode_joint(epoch_ns: int, t: FloatArray, names: Sequence[str],
                  columns: dict[str, FloatArray]) -> list[bytes]:
    return encode_joint_states(_stamps_ns(epoch_ns, t), names, columns)


def _encode_range(epoch_ns: int, t: FloatArray, frame: str,
                  ranges: FloatArray) -> list[bytes]:
    return encode_ranges(_stamps_ns(epoch_ns, t), frame, ranges)


def moving(t: float, state: bool) -> Stamped:
    """A hub/moving message at ``t``."""
    return (t, contract.TOPIC_HUB_MOVING.name, serialize_message(Bool(data=state)))


def initial_messages() -> list[Stamped]:
    """What the twin publishes as it starts: the hub is not moving."""
    return [moving(0.0, False)]


def _tagged(t: FloatArray, topic: str, data: list[bytes]) -> list[Stamped]:
    return [(float(ti), topic, d) for ti, d in zip(t.tolist(), data, strict=True)]


def chunk_messages(chunk: Chunk, epoch_ns: int, cable_names: Sequence[str]) -> list[Stamped]:
    """The contract's messages of one physics chunk, stamped on the run's epoch."""
    out: list[Stamped] = []
    joint = [contract.JOINT_NAME]
    if len(chunk.joint_t):
        out += _tagged(chunk.joint_t, contract.TOPIC_JOINT_STATES.name, _encode_joint(
            epoch_ns, chunk.joint_t, joint, {"position": chunk.joint[:, 0:1],
                                             "velocity": chunk.joint[:, 1:2],
                                             "effort": chunk.joint[:, 2:3]}))
        if cable_names:
            out += _tagged(chunk.joint_t, contract.TOPIC_TWIN_TENSIONS.name, _encode_joint(
                epoch_ns, chunk.joint_t, cable_names, {"effort": chunk.tensions}))
    if len(chunk.reference_t):
        out += _tagged(chunk.reference_t, contract.TOPIC_HUB_REFERENCE.name, _encode_joint(
            epoch_ns, chunk.reference_t, joint, {"position": chunk.reference[:, 0:1],
                                                 "velocity": chunk.reference[:, 1:2],
                                                 "effort": chunk.reference[:, 2:3]}))
    if len(chunk.laser_t):
        out += _tagged(chunk.laser_t, contract.TOPIC_LASER_TIP.name, _encode_range(
            epoch_ns, chunk.laser_t, contract.FRAME_LASER_TIP.name, chunk.laser[:, 0]))
        out += _tagged(chunk.laser_t, contract.TOPIC_LASER_MID.name, _encode_range(
            epoch_ns, chunk.laser_t, contract.FRAME_LASER_MID.name, chunk.laser[:, 1]))
    for t, rising in chunk.trigger:
        msg = TimeReference()
        msg.header.stamp = stamp(epoch_ns, t)
        msg.time_ref = stamp(epoch_ns, t)
        msg.source = contract.TRIGGER_RISING if rising else contract.TRIGGER_FALLING
        out.append((t, contract.TOPIC_TRIGGER.name, serialize_message(msg)))
    for t, state in chunk.moving:
        out.append(moving(t, state))
    if len(chunk.curve_t):
        out += _tagged(chunk.curve_t, contract.TOPIC_TWIN_CURVE.name,
                       _encode_curve(epoch_ns, chunk.curve_t, chunk.curves))
        if chunk.cable_anchors_y:
            out += _tagged(chunk.curve_t, contract.TOPIC_TWIN_CABLES.name, encode_cables(
                _stamps_ns(epoch_ns, chunk.curve_t), chunk.cable_anchors_y, chunk.cable_ends,
                chunk.cable_tensions))
    out.sort(key=lambda item: item[0])
    return out


def _encode_curve(epoch_ns: int, t: FloatArray,
                  curves: FloatArray) -> list[bytes]:
    """``curves``: (n, points, 2) joint positions [m] in the hub frame."""
    return encode_curves(_stamps_ns(epoch_ns, t), curves)


def result_message(stamp_ns: int, name: str, text: str, ok: bool = False) -> bytes:
    """One hub/result message (a request's, or the stream's, outcome)."""
    msg = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN, name=name, message=text,
        hardware_id="twin")])
    msg.header.stamp.sec, msg.header.stamp.nanosec = from_ns(stamp_ns)
    return bytes(serialize_message(msg))
