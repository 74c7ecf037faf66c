"""Templates give the bytes rclpy's type support gives, for arrays of samples."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState, Range

from flm_common.cdr_template import CdrTemplate, sentinel
from flm_common.stamps import split_stamps


def range_template(frame: str) -> CdrTemplate:
    msg = Range()
    msg.header.stamp.sec = sentinel("<i4", 0)
    msg.header.stamp.nanosec = sentinel("<u4", 0)
    msg.header.frame_id = frame
    msg.min_range, msg.max_range = 0.05, 0.15
    msg.range = sentinel("<f4", 0)
    return CdrTemplate(serialize_message(msg),
                       [("sec", "<i4", 0), ("nanosec", "<u4", 0), ("range", "<f4", 0)])


@pytest.mark.parametrize("frame", ["", "a", "laser_tip", "abc", "a_longer_frame_name"])
def test_range_rows_deserialize_to_the_values(frame: str) -> None:
    rng = np.random.default_rng(1)
    ns = rng.integers(0, (2**31 - 1) * 10**9, 50)  # int32 seconds
    sec, nanosec = split_stamps(ns)
    ranges = np.concatenate([rng.uniform(0.05, 0.15, 47), [np.inf, -np.inf, np.nan]])
    rows = range_template(frame).encode({"sec": sec, "nanosec": nanosec, "range": ranges})
    assert len(rows) == 50
    for i, row in enumerate(rows):
        msg = deserialize_message(row, Range)
        assert msg.header.frame_id == frame
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == ns[i]
        assert np.float32(msg.range) == np.float32(ranges[i]) or np.isnan(ranges[i])
        assert (msg.min_range, msg.max_range) == (np.float32(0.05), np.float32(0.15))


@pytest.mark.parametrize(("names", "arrays"), [
    (["hub_joint"], ("position", "velocity", "effort")),
    (["c1_tip", "c1_mid", "c2_tip", "c2_mid"], ("effort",)),
    (["a", "bb"], ("effort",)),
])
def test_joint_state_rows_match_rclpy_and_strict_readers(names: list[str],
                                                         arrays: tuple[str, ...]) -> None:
    proto = JointState()
    proto.header.stamp.sec = sentinel("<i4", 0)
    proto.header.stamp.nanosec = sentinel("<u4", 0)
    proto.name = names
    fields = [("sec", "<i4", 0), ("nanosec", "<u4", 0)]
    k = 0
    for array in arrays:
        setattr(proto, array, [sentinel("<f8", k + j) for j in range(len(names))])
        fields += [(f"{array}{j}", "<f8", k + j) for j in range(len(names))]
        k += len(names)
    template = CdrTemplate(serialize_message(proto), fields, ends_with_last_field=True)
    rng = np.random.default_rng(2)
    values = {f: rng.normal(size=7) for f, _, _ in fields[2:]}
    values["sec"] = np.arange(7)
    values["nanosec"] = np.arange(7) * 1000
    store = get_typestore(Stores.ROS2_JAZZY)
    for i, row in enumerate(template.encode(values)):
        msg = deserialize_message(row, JointState)
        assert list(msg.name) == names
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (i, 1000 * i)
        for array in arrays:
            assert list(getattr(msg, array)) == [values[f"{array}{j}"][i]
                                                 for j in range(len(names))]
        strict = store.deserialize_cdr(row, "sensor_msgs/msg/JointState")
        assert list(strict.name) == names


def test_a_field_that_is_not_in_the_prototype_is_refused() -> None:
    msg = Range()
    msg.range = 0.1
    with pytest.raises(ValueError, match="range"):
        CdrTemplate(serialize_message(msg), [("range", "<f4", 0)])


def test_a_column_of_the_wrong_length_is_refused() -> None:
    template = range_template("x")
    with pytest.raises(ValueError, match="nanosec"):
        template.encode({"sec": [1, 2], "nanosec": [1], "range": [0.1, 0.1]})


@pytest.mark.parametrize(("move_time", "angle", "rate", "accel"), [
    (0.0, 0.0, 0.0, 0.0), (0.0036, 0.12, -0.5, 6.9), (1.25, -3.0, 2.0, -10.0),
    (61.999999999, 1e-9, 1e-12, 9.0)])
def test_a_setpoint_stream_message_reads_the_same_in_rclpy_and_rosbags(move_time, angle, rate,
                                                                      accel) -> None:
    """hub/setpoint_stream as the vibration_controller publishes it (and the twin's
    closed-loop bags record it): rclpy (what hub_driver reads) and rosbags' strict CDR reader
    (what a bag's user reads) decode the same setpoint. Built by rclpy's serialize_message,
    the empty effort left its buffer 4 bytes too long, and rosbags refused every recorded
    setpoint."""
    from trajectory_msgs.msg import JointTrajectory

    from flm_common.message_templates import stream_message
    from flm_common.setpoint_stream import StreamedSetpoint

    stamp = 1_798_109_114_536_581_721
    data = stream_message(stamp, StreamedSetpoint(move_time, angle, rate, accel))
    ours = deserialize_message(data, JointTrajectory)
    theirs = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(
        data, "trajectory_msgs/msg/JointTrajectory")
    for msg in (ours, theirs):
        assert list(msg.joint_names) == ["hub_joint"]
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
        (point,) = msg.points
        assert list(point.positions) == [angle] and list(point.velocities) == [rate]
        assert list(point.accelerations) == [accel] and len(point.effort) == 0
        d = point.time_from_start
        assert d.sec * 10**9 + d.nanosec == round(move_time * 1e9)
