"""Stamps and nanoseconds, against builtin_interfaces' own Time (its sec/nanosec fields and their
ranges) and rclpy's Time, which define the convention."""

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from rclpy.time import Time as RclpyTime

from flm_common.stamps import (
    from_ns,
    join_stamps,
    seconds_to_ns,
    split_stamps,
    to_ns,
    to_s,
)


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_800_000_000_123_456_789])
def test_nanoseconds_and_stamps_round_trip_as_rclpy_has_them(ns):
    sec, nanosec = from_ns(ns)
    msg = Time(sec=sec, nanosec=nanosec)  # the message refuses a nanosec out of [0, 1e9)
    assert to_ns(msg) == ns == RclpyTime.from_msg(msg).nanoseconds
    assert (sec, nanosec) == (RclpyTime(nanoseconds=ns).to_msg().sec,
                              RclpyTime(nanoseconds=ns).to_msg().nanosec)


def test_arrays_split_and_join_like_the_scalars():
    ns = np.array([0, 5, 1_000_000_001, 1_800_000_000_999_999_999])
    sec, nanosec = split_stamps(ns)
    assert [from_ns(int(n)) for n in ns] == list(zip(sec.tolist(), nanosec.tolist(),
                                                     strict=True))
    assert np.array_equal(join_stamps(sec, nanosec), ns)


def test_durations_in_seconds():
    assert to_s(Duration(sec=1, nanosec=500_000_000)) == 1.5
    assert from_ns(seconds_to_ns(0.8)) == (0, 800_000_000)


@pytest.mark.parametrize(("sec", "nanosec"), [(0, 1), (1_798_000_000, 999_999_999),
                                              (-5, 500_000_000)])
def test_header_stamp_ns_reads_what_rclpys_serializer_wrote(sec, nanosec):
    """Outside reference: rclpy's own CDR serializer, for two message types with a header."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState, Range

    from flm_common.stamps import header_stamp_ns

    for msg in (Range(), JointState(name=["hub"], position=[1.0])):
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = "tip_laser"
        assert header_stamp_ns(serialize_message(msg)) == sec * 10**9 + nanosec
    with pytest.raises(ValueError, match="CDR"):
        header_stamp_ns(b"\x00\x00")
