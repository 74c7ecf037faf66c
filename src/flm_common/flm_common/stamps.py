"""ROS time stamps (builtin_interfaces Time and Duration: sec, nanosec) and integer nanoseconds,
converted in one place, scalars and arrays alike."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from flm_common.clock import Clock

__all__ = ["NS_PER_S", "from_ns", "header_stamp_ns", "join_stamps", "run_epoch_ns",
           "seconds_to_ns", "split_stamps", "to_ns", "to_s"]

NS_PER_S = 1_000_000_000


def header_stamp_ns(cdr: bytes | memoryview) -> int:
    """The header stamp [ns] of a serialized message whose first field is a std_msgs/Header
    (Range, JointState, ...), read from its CDR bytes without decoding the message: after the
    4-byte encapsulation header, the stamp's sec (int32) and nanosec (uint32), little-endian
    (what rclpy serializes on every supported platform)."""
    data = bytes(cdr[:12])
    if len(data) < 12 or data[1] != 0x01:  # CDR_LE
        raise ValueError("not a little-endian CDR message with a header")
    return int.from_bytes(data[4:8], "little", signed=True) * NS_PER_S + \
        int.from_bytes(data[8:12], "little")


def run_epoch_ns(clock: Clock | None = None) -> int:
    """``clock``'s wall time now (default: the system's), in whole milliseconds [ns]: a
    simulated run's time 0 (the twin's batch bags, the live twin off real time), so that its
    stamps are never ROS's unset time 0 and sort with the rig's on one time line."""
    if clock is None:
        from flm_common.clock import SYSTEM_CLOCK

        clock = SYSTEM_CLOCK
    return clock.wall_ns() // 1_000_000 * 1_000_000


def to_ns(stamp: Any) -> int:
    """A Time or Duration (anything with sec and nanosec) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def to_s(stamp: Any) -> float:
    """A Time or Duration in seconds (a float: for durations and differences, not for keys)."""
    return int(stamp.sec) + 1e-9 * int(stamp.nanosec)


def from_ns(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of integer nanoseconds (nanosec in [0, 1e9), as ROS wants it)."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def seconds_to_ns(seconds: float) -> int:
    """Seconds as integer nanoseconds, rounded."""
    return round(seconds * 1e9)


def split_stamps(stamps_ns: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(sec, nanosec) arrays of integer nanosecond stamps."""
    ns = np.asarray(stamps_ns, dtype=np.int64)
    return ns // NS_PER_S, ns % NS_PER_S


def join_stamps(sec: npt.ArrayLike, nanosec: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Integer nanosecond stamps of (sec, nanosec) arrays."""
    return np.asarray(sec, dtype=np.int64) * NS_PER_S + np.asarray(nanosec, dtype=np.int64)
