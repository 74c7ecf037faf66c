"""The robot description and the frames as a bag's messages (CDR bytes, rosbags' type store):
what robot_state_publisher would have published beside the contract topics, so that a bag
opens in Foxglove or RViz with the robot drawn. The recorder and the twin's batch bags write
them (flm_common.contract.VIEW_TOPICS): the URDF and the fixed frames once at the start, and
the hub's frame from the joint states at most ``TF_RATE_HZ`` a second. No rclpy."""

from __future__ import annotations

import math
from typing import Any

from flm_common import contract
from flm_common.bag.topics import typestore
from flm_common.robot_description import fixed_frames, urdf
from flm_common.stamps import from_ns

__all__ = ["TF_RATE_HZ", "HubFrames", "description_cdr", "hub_frame_cdr",
           "static_frames_cdr"]

#: at most this many hub frames a second in a bag (a viewer draws at 60 Hz)
TF_RATE_HZ = 50.0
_STORE = typestore()
_T = _STORE.types


def _time(stamp_ns: int) -> Any:
    sec, nanosec = from_ns(stamp_ns)
    return _T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _transform(stamp_ns: int, parent: str, child: str, xyz: tuple[float, float, float],
               yaw: float) -> Any:
    header = _T["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=parent)
    translation = _T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2])
    rotation = _T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                  w=math.cos(yaw / 2))
    return _T["geometry_msgs/msg/TransformStamped"](
        header=header, child_frame_id=child,
        transform=_T["geometry_msgs/msg/Transform"](translation=translation, rotation=rotation))


def _tf_message(transforms: list[Any]) -> bytes:
    msg = _T["tf2_msgs/msg/TFMessage"](transforms=transforms)
    return bytes(_STORE.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))


def description_cdr() -> bytes:
    """``robot_description``: the URDF as a std_msgs/String."""
    return bytes(_STORE.serialize_cdr(_T["std_msgs/msg/String"](data=urdf()),
                                      "std_msgs/msg/String"))


def static_frames_cdr(stamp_ns: int) -> bytes:
    """``/tf_static``: every fixed frame of the URDF, stamped ``stamp_ns``."""
    return _tf_message([_transform(stamp_ns, f.parent, f.name, f.xyz, f.yaw)
                        for f in fixed_frames()])


def hub_frame_cdr(angle: float, stamp_ns: int) -> bytes:
    """``/tf``: base_link -> hub_link at hub angle ``angle`` [rad], stamped ``stamp_ns``."""
    return _tf_message([_transform(stamp_ns, contract.FRAME_BASE.name, contract.FRAME_HUB.name,
                                   (0.0, 0.0, 0.0), angle)])


class HubFrames:
    """The hub's frame from a stream of joint states, at most ``rate_hz`` a second of their
    log time: :meth:`offer` decodes a joint state only when a frame is due (so a recorder
    decodes 50 of its 250 a second)."""

    def __init__(self, rate_hz: float = TF_RATE_HZ) -> None:
        self.period_ns = round(1e9 / rate_hz)
        self._next_ns: int | None = None

    def offer(self, log_time_ns: int, joint_state: bytes) -> bytes | None:
        """The /tf message for this joint state (its CDR bytes) if one is due, else None."""
        if self._next_ns is not None and log_time_ns < self._next_ns:
            return None
        msg = _STORE.deserialize_cdr(joint_state, contract.TOPIC_JOINT_STATES.msg_type)
        if not len(msg.position):
            return None
        self._next_ns = log_time_ns + self.period_ns
        stamp = msg.header.stamp
        return hub_frame_cdr(float(msg.position[0]), stamp.sec * 10**9 + stamp.nanosec)
