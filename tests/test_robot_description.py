"""The rig's URDF (flm_common.robot_description, installed as flm_bringup's urdf/flm.urdf) read
by yourdfpy, an independent URDF parser: its frames are exactly the contract's frame ids, its
joint is hub_driver's joint with hub_driver's default limits, each laser sits at its x and
standoff with its beam along +y of hub_link (so a range is standoff + deflection), and the
geometry is the twin's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from flm_common import contract
from flm_common.robot_description import urdf
from flm_driver.hub_parameters import HUB_DRIVER
from flm_sim.physics.config import preset

ROOT = Path(__file__).resolve().parents[1]
INSTALLED = ROOT / "src" / "flm_bringup" / "urdf" / "flm.urdf"


@pytest.fixture(scope="module")
def robot() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(INSTALLED), load_meshes=False, build_scene_graph=True)


def test_the_installed_file_is_the_generators_output():
    assert INSTALLED.read_text() == urdf(), \
        "python -m flm_common.robot_description > src/flm_bringup/urdf/flm.urdf"


def test_it_parses_and_its_frames_are_exactly_the_contracts(robot):
    assert robot.validate()
    assert set(robot.link_map) == {f.name for f in contract.FRAMES}
    assert robot.base_link == contract.FRAME_BASE.name


def test_hub_joint_is_the_drivers_with_its_default_limits(robot):
    defaults = {p.name: p.default for p in HUB_DRIVER}
    assert robot.actuated_joint_names == [contract.JOINT_NAME]
    joint = robot.joint_map[contract.JOINT_NAME]
    assert joint.type == "revolute" and list(joint.axis) == [0, 0, 1]
    assert (joint.parent, joint.child) == (contract.FRAME_BASE.name, contract.FRAME_HUB.name)
    assert joint.limit.lower == pytest.approx(math.radians(defaults["limits.min_deg"]), 1e-6)
    assert joint.limit.upper == pytest.approx(math.radians(defaults["limits.max_deg"]), 1e-6)
    assert joint.limit.velocity == pytest.approx(defaults["limits.max_velocity_rad_s"])


@pytest.mark.parametrize(("frame", "x"), [(contract.FRAME_LASER_TIP.name, contract.LASER_TIP_X_M),
                                          (contract.FRAME_LASER_MID.name, contract.LASER_MID_X_M)])
def test_each_laser_looks_at_the_link_from_its_standoff(robot, frame, x):
    angle = 0.3  # anywhere the hub is, the laser moves with it
    robot.update_cfg({contract.JOINT_NAME: angle})
    in_hub = robot.get_transform(frame, contract.FRAME_HUB.name)
    assert np.allclose(in_hub[:3, 3], [x, -contract.LASER_STANDOFF_M, 0.0])
    assert np.allclose(in_hub[:3, 0], [0.0, 1.0, 0.0])  # the beam (x) along +y of hub_link
    in_base = robot.get_transform(frame, contract.FRAME_BASE.name)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    assert np.allclose(in_base[:2, 3], rot @ [x, -contract.LASER_STANDOFF_M])


def test_the_geometry_is_the_twins():
    twin = preset("nominal")
    assert twin.link.length == contract.LINK_LENGTH_M
    assert (twin.link.width, twin.link.thickness) == (contract.LINK_WIDTH_M,
                                                      contract.LINK_THICKNESS_M)
    assert twin.cables.anchor_offset == contract.CABLE_ANCHOR_OFFSET_M
    assert twin.cables.attach_x[:2] == (contract.LINK_LENGTH_M, contract.SECOND_PAIR_X_M)
