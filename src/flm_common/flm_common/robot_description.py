"""The rig as a URDF (ROS's robot description): ``base_link``, the revolute ``hub_joint`` with
hub_driver's default limits, ``hub_link`` carrying the undeflected steel strip, the two laser
frames at their standoff and x pointing at the link, and the cable anchors. Every frame is a
frame of the contract (flm_common.contract.FRAMES); nothing else is. No rclpy: the launch files
hand the text to robot_state_publisher, ``flm view`` to Foxglove, and flm_bringup installs it
as ``urdf/flm.urdf`` (tests/test_robot_description.py keeps that file equal to this)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from flm_common import contract
from flm_common.hub_interface_parameters import HUB_INTERFACE

__all__ = ["FixedFrame", "JointLimits", "default_limits", "fixed_frames", "urdf"]


@dataclass(frozen=True)
class JointLimits:
    """hub_joint's limits in the hub frame: angles [rad], rate [rad/s], effort [N m]."""

    lower: float
    upper: float
    velocity: float
    effort: float = contract.HUB_EFFORT_LIMIT_NM


@dataclass(frozen=True)
class FixedFrame:
    """A frame fixed in ``parent``: its origin [m] and yaw about z [rad]."""

    name: str
    parent: str
    xyz: tuple[float, float, float]
    yaw: float = 0.0


def default_limits() -> JointLimits:
    """hub_driver's (and the twin's) ``limits.*`` defaults."""
    defaults = {p.name: p.default for p in HUB_INTERFACE}
    return JointLimits(math.radians(float(defaults["limits.min_deg"])),
                       math.radians(float(defaults["limits.max_deg"])),
                       float(defaults["limits.max_velocity_rad_s"]))


def fixed_frames() -> tuple[FixedFrame, ...]:
    """The frames fixed in hub_link: each laser at its x and standoff, its beam (x axis) along
    +y of hub_link, so that a range is standoff + deflection; the cable anchors."""
    hub = contract.FRAME_HUB.name
    standoff = contract.LASER_STANDOFF_M
    return (
        FixedFrame(contract.FRAME_LASER_TIP.name, hub, (contract.LASER_TIP_X_M, -standoff, 0.0),
                   math.pi / 2),
        FixedFrame(contract.FRAME_LASER_MID.name, hub, (contract.LASER_MID_X_M, -standoff, 0.0),
                   math.pi / 2),
        FixedFrame(contract.FRAME_CABLE_HUB_POS.name, hub,
                   (0.0, contract.CABLE_ANCHOR_OFFSET_M, 0.0)),
        FixedFrame(contract.FRAME_CABLE_HUB_NEG.name, hub,
                   (0.0, -contract.CABLE_ANCHOR_OFFSET_M, 0.0)),
        FixedFrame(contract.FRAME_CABLE_TIP.name, hub, (contract.LINK_LENGTH_M, 0.0, 0.0)),
        FixedFrame(contract.FRAME_CABLE_SECOND.name, hub, (contract.SECOND_PAIR_X_M, 0.0, 0.0)),
    )


def _f(x: float) -> str:
    return f"{x:.12g}"


def _origin(parent: ET.Element, xyz: tuple[float, float, float], yaw: float = 0.0) -> None:
    ET.SubElement(parent, "origin", xyz=" ".join(_f(v) for v in xyz), rpy=f"0 0 {_f(yaw)}")


def _visual(link: ET.Element, xyz: tuple[float, float, float], geometry: str,
            size: dict[str, str], material: str) -> None:
    visual = ET.SubElement(link, "visual")
    _origin(visual, xyz)
    ET.SubElement(ET.SubElement(visual, "geometry"), geometry, size)
    ET.SubElement(visual, "material", name=material)


def urdf(limits: JointLimits | None = None) -> str:
    """The robot description (URDF text), hub_joint limited by ``limits`` (default: the
    driver's defaults)."""
    limits = limits or default_limits()
    robot = ET.Element("robot", name="flm")
    for name, rgba in (("housing", "0.2 0.2 0.2 1"), ("steel", "0.75 0.75 0.8 1"),
                       ("laser", "0.9 0.1 0.1 1"), ("anchor", "0.1 0.4 0.9 1")):
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=rgba)
    base = ET.SubElement(robot, "link", name=contract.FRAME_BASE.name)
    # the servo housing, 54 x 54 x 108 mm, below the hub
    _visual(base, (0.0, 0.0, -0.054), "box", {"size": "0.054 0.054 0.108"}, "housing")
    hub = ET.SubElement(robot, "link", name=contract.FRAME_HUB.name)
    # the undeflected strip, from the shaft axis to the tip, 30 mm wide along z
    _visual(hub, (contract.LINK_LENGTH_M / 2, 0.0, 0.0), "box",
            {"size": f"{_f(contract.LINK_LENGTH_M)} {_f(contract.LINK_THICKNESS_M)} "
                     f"{_f(contract.LINK_WIDTH_M)}"}, "steel")
    joint = ET.SubElement(robot, "joint", name=contract.JOINT_NAME, type="revolute")
    ET.SubElement(joint, "parent", link=contract.FRAME_BASE.name)
    ET.SubElement(joint, "child", link=contract.FRAME_HUB.name)
    _origin(joint, (0.0, 0.0, 0.0))
    ET.SubElement(joint, "axis", xyz="0 0 1")
    ET.SubElement(joint, "limit", lower=_f(limits.lower), upper=_f(limits.upper),
                  velocity=_f(limits.velocity), effort=_f(limits.effort))
    for frame in fixed_frames():
        link = ET.SubElement(robot, "link", name=frame.name)
        if frame.name.startswith("laser"):
            _visual(link, (-0.02, 0.0, 0.0), "box", {"size": "0.04 0.02 0.03"}, "laser")
        else:
            _visual(link, (0.0, 0.0, 0.0), "sphere", {"radius": "0.004"}, "anchor")
        fixed = ET.SubElement(robot, "joint", name=f"{frame.name}_joint", type="fixed")
        ET.SubElement(fixed, "parent", link=frame.parent)
        ET.SubElement(fixed, "child", link=frame.name)
        _origin(fixed, frame.xyz, frame.yaw)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


if __name__ == "__main__":  # python -m flm_common.robot_description > src/flm_bringup/urdf/flm.urdf
    print(urdf(), end="")
