"""The contract's high-rate messages as serialized bytes in bulk, for every node that publishes
them (the twin, daq) and for the bag writer: templates serialized once by rclpy's type support
and filled by flm_common.cdr_template. Publishers send the bytes as they are
(``publisher.publish(data)``)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy.typing as npt
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState, Range

from flm_common import contract
from flm_common.arrays import FloatArray
from flm_common.cdr_template import CdrTemplate, sentinel
from flm_common.stamps import split_stamps

__all__ = ["encode_joint_states", "encode_ranges", "joint_template", "range_template",
           "sentinel_stamp"]


def sentinel_stamp() -> Time:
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
