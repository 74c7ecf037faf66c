"""The contract's high-rate messages as serialized bytes in bulk, for every node that publishes
them (the twin, daq) and for the bag writer: templates serialized once by rclpy's type support
and filled by flm_common.cdr_template. Publishers send the bytes as they are
(``publisher.publish(data)``)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy.typing as npt
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker

from flm_common import contract
from flm_common.arrays import FloatArray
from flm_common.cdr_template import CdrTemplate, sentinel
from flm_common.setpoint_stream import StreamedSetpoint
from flm_common.stamps import from_ns, split_stamps

__all__ = [
    "cable_colors",
    "cables_template",
    "curve_template",
    "encode_cables",
    "encode_curves",
    "encode_joint_states",
    "encode_ranges",
    "joint_template",
    "range_template",
    "sentinel_stamp",
    "stream_message",
    "stream_template",
]


def sentinel_stamp() -> Time:
    """A Time whose bytes a template finds and overwrites."""
    return Time(sec=int(sentinel("<i4", 0)), nanosec=int(sentinel("<u4", 0)))


@cache
def range_template(frame: str) -> CdrTemplate:
    """A laser's Range: the contract's radiation type, field of view and measuring range."""
    msg = Range()
    msg.header.stamp = sentinel_stamp()
    msg.header.frame_id = frame
    msg.radiation_type = Range.INFRARED
    msg.field_of_view = contract.RANGE_FIELD_OF_VIEW_RAD
    msg.min_range = contract.LASER_MIN_RANGE_M
    msg.max_range = contract.LASER_MAX_RANGE_M
    msg.range = sentinel("<f4", 0)
    return CdrTemplate(serialize_message(msg),
                       [("sec", "<i4", 0), ("nanosec", "<u4", 0), ("range", "<f4", 0)])


@cache
def joint_template(names: tuple[str, ...], arrays: tuple[str, ...]) -> CdrTemplate:
    """A JointState with ``names`` and, of position/velocity/effort, only ``arrays`` filled."""
    msg = JointState()
    msg.header.stamp = sentinel_stamp()
    msg.name = list(names)
    fields = [("sec", "<i4", 0), ("nanosec", "<u4", 0)]
    k = 0
    for array in arrays:
        values = []
        for j in range(len(names)):
            values.append(sentinel("<f8", k))
            fields.append((f"{array}{j}", "<f8", k))
            k += 1
        setattr(msg, array, values)
    # effort is filled in every use and is the message's last member
    return CdrTemplate(serialize_message(msg), fields, ends_with_last_field=arrays[-1] == "effort")


def encode_ranges(stamps_ns: npt.ArrayLike, frame: str, ranges: npt.ArrayLike) -> list[bytes]:
    """One serialized Range per sample: stamps [ns since the epoch], ranges [m]."""
    sec, nanosec = split_stamps(stamps_ns)
    return range_template(frame).encode({"sec": sec, "nanosec": nanosec, "range": ranges})


def encode_joint_states(stamps_ns: npt.ArrayLike, names: Sequence[str],
                        columns: dict[str, FloatArray]) -> list[bytes]:
    """``columns``: per array (position/velocity/effort), an (n, len(names)) array."""
    template = joint_template(tuple(names), tuple(columns))
    sec, nanosec = split_stamps(stamps_ns)
    values: dict[str, npt.ArrayLike] = {"sec": sec, "nanosec": nanosec}
    for array, data in columns.items():
        for j in range(len(names)):
            values[f"{array}{j}"] = data[:, j]
    return template.encode(values)


def _hub_marker(ns: str, kind: int, width: float) -> Marker:
    """A template's prototype Marker in the hub frame, its stamp the sentinels."""
    msg = Marker()
    msg.header.stamp = sentinel_stamp()
    msg.header.frame_id = contract.FRAME_HUB.name
    msg.ns = ns
    msg.id = 0
    msg.type = kind
    msg.action = Marker.ADD
    msg.pose.orientation.w = 1.0
    msg.scale.x = width
    return msg


@cache
def curve_template(points: int) -> CdrTemplate:
    """The twin's deflection curve: a line strip through the joints in the hub frame, for
    RViz."""
    msg = _hub_marker("deflection", Marker.LINE_STRIP, 0.002)
    msg.color.r, msg.color.g, msg.color.b, msg.color.a = 0.9, 0.4, 0.1, 1.0
    msg.points = [Point(x=sentinel("<f8", 2 * j), y=sentinel("<f8", 2 * j + 1), z=0.0)
                  for j in range(points)]
    fields = [("sec", "<i4", 0), ("nanosec", "<u4", 0)]
    for j in range(points):
        fields += [(f"x{j}", "<f8", 2 * j), (f"y{j}", "<f8", 2 * j + 1)]
    return CdrTemplate(serialize_message(msg), fields)


def encode_curves(stamps_ns: npt.ArrayLike, curves: FloatArray) -> list[bytes]:
    """One serialized curve Marker per sample: ``curves`` (n, points, 2) joint positions [m]
    in the hub frame."""
    points = curves.shape[1]
    sec, nanosec = split_stamps(stamps_ns)
    values: dict[str, npt.ArrayLike] = {"sec": sec, "nanosec": nanosec}
    for j in range(points):
        values[f"x{j}"] = curves[:, j, 0]
        values[f"y{j}"] = curves[:, j, 1]
    return curve_template(points).encode(values)


@cache
def cables_template(anchors_y: tuple[float, ...]) -> CdrTemplate:
    """The twin's cables: a LINE_LIST in the hub frame, one segment per cable from its hub
    anchor (0, anchors_y[j]) to its attachment on the link (filled), both ends in the cable's
    tension color (filled)."""
    msg = _hub_marker("cables", Marker.LINE_LIST, 0.0015)
    msg.color.a = 1.0
    fields = [("sec", "<i4", 0), ("nanosec", "<u4", 0)]
    for j, y in enumerate(anchors_y):
        msg.points.append(Point(x=0.0, y=y, z=0.0))
        msg.points.append(Point(x=sentinel("<f8", 2 * j), y=sentinel("<f8", 2 * j + 1), z=0.0))
        fields += [(f"x{j}", "<f8", 2 * j), (f"y{j}", "<f8", 2 * j + 1)]
        for end in range(2):
            k = 4 * j + 2 * end
            msg.colors.append(ColorRGBA(r=sentinel("<f4", k), g=sentinel("<f4", k + 1), b=0.0,
                                        a=1.0))
            fields += [(f"r{j}_{end}", "<f4", k), (f"g{j}_{end}", "<f4", k + 1)]
    return CdrTemplate(serialize_message(msg), fields)


def cable_colors(tensions: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Red and green of a cable at each tension [N]: green slack, red at
    contract.CABLE_COLOR_FULL_SCALE_N and beyond."""
    import numpy as np

    red = np.clip(np.asarray(tensions, dtype=float) / contract.CABLE_COLOR_FULL_SCALE_N,
                  0.0, 1.0)
    return red, 1.0 - red


def encode_cables(stamps_ns: npt.ArrayLike, anchors_y: Sequence[float], ends: FloatArray,
                  tensions: FloatArray) -> list[bytes]:
    """One serialized cable Marker per sample: ``ends`` (n, cables, 2) each cable's attachment
    [m] in the hub frame, ``tensions`` (n, cables) [N]."""
    sec, nanosec = split_stamps(stamps_ns)
    values: dict[str, npt.ArrayLike] = {"sec": sec, "nanosec": nanosec}
    for j in range(len(anchors_y)):
        values[f"x{j}"] = ends[:, j, 0]
        values[f"y{j}"] = ends[:, j, 1]
        red, green = cable_colors(tensions[:, j])
        for end in range(2):
            values[f"r{j}_{end}"] = red
            values[f"g{j}_{end}"] = green
    return cables_template(tuple(anchors_y)).encode(values)


@cache
def stream_template() -> CdrTemplate:
    """A hub/setpoint_stream JointTrajectory: one point of the hub joint, its angle, rate and
    acceleration (no effort), its time from the move's start the message's last member."""
    msg = JointTrajectory()
    msg.header.stamp = sentinel_stamp()
    msg.joint_names = [contract.JOINT_NAME]
    msg.points = [JointTrajectoryPoint(
        positions=[sentinel("<f8", 0)], velocities=[sentinel("<f8", 1)],
        accelerations=[sentinel("<f8", 2)],
        time_from_start=Duration(sec=int(sentinel("<i4", 1)), nanosec=int(sentinel("<u4", 1))))]
    # the empty effort before time_from_start made Fast-CDR's buffer 4 bytes too long (what
    # rosbags refused in every recorded setpoint): the message ends with its nanosec
    return CdrTemplate(serialize_message(msg), [
        ("sec", "<i4", 0), ("nanosec", "<u4", 0), ("angle", "<f8", 0), ("rate", "<f8", 1),
        ("accel", "<f8", 2), ("t_sec", "<i4", 1), ("t_nanosec", "<u4", 1)],
        ends_with_last_field=True)


def stream_message(stamp_ns: int, setpoint: StreamedSetpoint) -> bytes:
    """One hub/setpoint_stream message, as the vibration_controller node sends it."""
    sec, nanosec = from_ns(stamp_ns)
    t_sec, t_nanosec = from_ns(round(setpoint.move_time * 1e9))
    return stream_template().encode({
        "sec": [sec], "nanosec": [nanosec], "angle": [setpoint.angle], "rate": [setpoint.rate],
        "accel": [setpoint.accel], "t_sec": [t_sec], "t_nanosec": [t_nanosec]})[0]
