"""The viewers' layouts name only what exists: every topic a PlotJuggler, Foxglove or RViz
layout names is a contract topic under the bringup's namespace /flm (or what
robot_state_publisher publishes there), and every field is a field of that topic's message
type, as rosbags' type store (the ROS 2 Jazzy definitions) has it. The layouts' formats:
PlotJuggler's layout XML (curve names /topic/field, /topic/<joint name>/field for a
JointState), Foxglove's layout JSON (message paths /topic.field[index]), RViz 2's .rviz YAML."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from flm_common import contract

SHARE = Path(__file__).resolve().parents[1]
STORE = get_typestore(Stores.ROS2_JAZZY)
NS = contract.NAMESPACE
#: what robot_state_publisher adds: topic -> type
EXTRA = {f"{NS}/robot_description": "std_msgs/msg/String", "/tf": "tf2_msgs/msg/TFMessage",
         "/tf_static": "tf2_msgs/msg/TFMessage"}
#: the names a JointState topic carries (sensor_msgs/JointState.name)
JOINT_NAMES = {contract.TOPIC_JOINT_STATES.name: [contract.JOINT_NAME],
               contract.TOPIC_HUB_REFERENCE.name: [contract.JOINT_NAME],
               contract.TOPIC_TWIN_TENSIONS.name: [f"pair{p}_{s}" for p in (1, 2)
                                                   for s in ("pos", "neg")]}


def topic_types() -> dict[str, str]:
    out = {}
    for t in contract.TOPICS:
        out[t.name if t.name.startswith("/") else f"{NS}/{t.name}"] = t.msg_type
    return {**out, **EXTRA}


def relative(topic: str) -> str:
    return topic.removeprefix(f"{NS}/")


def field_type(msgtype: str, path: list[str]) -> str:
    """Walk ``path`` (names, ``name[index]``) through ``msgtype``; KeyError if a step is not a
    field. The type at its end (``primitive`` for a number)."""
    for step in path:
        name = re.sub(r"\[\d+\]$", "", step)
        fields = dict(STORE.fielddefs[msgtype][1])
        kind, detail = fields[name]  # KeyError: no such field
        if kind == 1:  # primitive
            msgtype = "primitive"
        elif kind == 2:  # a message
            msgtype = detail[1] if isinstance(detail, tuple) else detail
        else:  # an array or a sequence of one
            inner = detail[0]
            msgtype = "primitive" if inner[0] == 1 else inner[1]
            assert step.endswith("]"), f"{step}: an array needs an index"
    return msgtype


#: a layout per set-up: one cable pair (the default) and two
PLOTJUGGLER = ("flm.plotjuggler.xml", "flm_2pairs.plotjuggler.xml")
FOXGLOVE = ("flm.foxglove.json", "flm_2pairs.foxglove.json")


@pytest.mark.parametrize("layout", PLOTJUGGLER)
def test_plotjuggler_curves_are_contract_fields(layout):
    root = ET.parse(SHARE / "layouts" / layout).getroot()
    math = {s.get("name"): s for s in root.iter("snippet")}
    names = [c.get("name") for c in root.iter("curve")]
    for snippet in math.values():
        names += [snippet.findtext("linked_source")]
        names += [e.text for e in snippet.find("additional_sources")]
    types = topic_types()
    checked = 0
    for name in names:
        if name in math:
            continue
        topic = next((t for t in sorted(types, key=len, reverse=True)
                      if name.startswith(t + "/")), None)
        assert topic is not None, f"{name}: no contract topic"
        rest = name[len(topic) + 1:].split("/")
        joints = JOINT_NAMES.get(relative(topic))
        if joints is not None:  # /topic/<name>/position
            assert rest[0] in joints and len(rest) == 2, name
            rest = [f"{rest[1]}[0]"]
        assert field_type(types[topic], rest) == "primitive", name
        checked += 1
    assert checked >= 9


@pytest.mark.parametrize("name", FOXGLOVE)
def test_foxglove_paths_are_contract_fields(name):
    layout = json.loads((SHARE / "layouts" / name).read_text())
    types = topic_types()
    scripts = {}
    for node in layout["userNodes"].values():
        source = node["sourceCode"]
        output = re.search(r'export const output = "([^"]+)"', source).group(1)
        inputs = re.search(r"export const inputs = \[([^\]]*)\]", source).group(1)
        scripts[output] = [s.strip().strip('"') for s in inputs.split(",")]
        for topic in scripts[output]:
            assert topic in types, topic
    checked = 0
    for panel, config in layout["configById"].items():
        for path in config.get("paths", []):
            topic, _, fields = path["value"].partition(".")
            if topic in scripts:
                continue
            assert topic in types, f"{panel}: {topic}"
            assert field_type(types[topic], fields.split(".")) == "primitive", path["value"]
            checked += 1
        if panel.startswith("3D"):
            for topic in config["topics"]:
                assert topic in types, topic
            for layer in config["layers"].values():
                assert layer["topic"] in types, layer["topic"]
    assert checked >= 7  # every plot path but the script output was checked


def test_rviz_displays_are_contract_topics_with_their_qos():
    config = yaml.safe_load((SHARE / "rviz" / "flm.rviz").read_text())
    types = topic_types()
    by_name = {f"{NS}/{t.name}": t for t in contract.TOPICS}
    shown = []
    for display in config["Visualization Manager"]["Displays"]:
        topic = display.get("Topic") or display.get("Description Topic")
        if topic is None:
            continue
        name = topic["Value"]
        assert name in types, name
        shown.append(name)
        spec = by_name.get(name)
        if spec is not None:  # subscribed with the QoS the publishers offer
            assert (topic["Reliability Policy"] == "Reliable") == spec.qos.reliable, name
            assert (topic["Durability Policy"] == "Transient Local") == \
                spec.qos.transient_local, name
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == \
        contract.FRAME_BASE.name
    assert set(shown) == {f"{NS}/robot_description", f"{NS}/{contract.TOPIC_LASER_TIP.name}",
                          f"{NS}/{contract.TOPIC_LASER_MID.name}",
                          f"{NS}/{contract.TOPIC_TWIN_CURVE.name}",
                          f"{NS}/{contract.TOPIC_TWIN_CABLES.name}"}


@pytest.mark.parametrize("bad", ["/flm/laser/tip/rnage", "/flm/joint_states/hub/position"])
def test_a_misspelt_curve_is_caught(bad):
    types = topic_types()
    topic = next(t for t in sorted(types, key=len, reverse=True) if bad.startswith(t + "/"))
    rest = bad[len(topic) + 1:].split("/")
    joints = JOINT_NAMES.get(relative(topic))
    with pytest.raises((KeyError, AssertionError)):
        if joints is not None:
            assert rest[0] in joints
        field_type(types[topic], rest)
