"""The viewers' layouts opened on the bags they are for: every message path a Foxglove layout
names (its plots, its 3D panel's topics and layers, its user script's inputs) and every curve
a PlotJuggler layout names resolves in a twin bag of its set-up, the one-pair layouts in a
one-pair bag and the two-pair ones in a two-pair bag, read by rosbags (the bag's other side;
no flm reader). A two-pair layout on a one-pair bag names series the bag does not have."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from flm_sim.twin.bag import write_scenario

LAYOUTS = Path(__file__).resolve().parents[1] / "src" / "flm_bringup" / "layouts"
STORE = get_typestore(Stores.ROS2_JAZZY)
#: the layouts of each set-up (cable pairs)
FOR_PAIRS = {1: ("flm.foxglove.json", "flm.plotjuggler.xml"),
             2: ("flm_2pairs.foxglove.json", "flm_2pairs.plotjuggler.xml")}


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[int, dict[str, Any]]:
    """A one-pair and a two-pair twin bag (a move in it), as {topic: its first message}."""
    out = {}
    for pairs in FOR_PAIRS:
        path = tmp_path_factory.mktemp("layouts") / f"pairs{pairs}"
        write_scenario(path, {"cable_pairs": pairs}, 0.4, 0.1)
        first: dict[str, Any] = {}
        with Reader(path) as reader:
            for connection, _, raw in reader.messages():
                if connection.topic not in first:
                    first[connection.topic] = STORE.deserialize_cdr(raw, connection.msgtype)
        out[pairs] = first
    return out


def foxglove_paths(name: str) -> tuple[list[str], list[str]]:
    """(message paths ``/topic.field[i]``, topics) a Foxglove layout names, its scripts'
    outputs left out (they are computed, not recorded)."""
    layout = json.loads((LAYOUTS / name).read_text())
    outputs, topics = set(), []
    for node in layout["userNodes"].values():
        source = node["sourceCode"]
        outputs.add(re.search(r'export const output = "([^"]+)"', source).group(1))
        inputs = re.search(r"export const inputs = \[([^\]]*)\]", source).group(1)
        topics += [s.strip().strip('"') for s in inputs.split(",")]
    paths = []
    for panel, config in layout["configById"].items():
        paths += [p["value"] for p in config.get("paths", [])
                  if p["value"].partition(".")[0] not in outputs]
        if panel.startswith("3D"):
            topics += list(config["topics"])
            topics += [layer["topic"] for layer in config["layers"].values()]
    return paths, topics


def resolves(message: Any, fields: list[str]) -> bool:
    """Whether ``field[i].field...`` exists in ``message`` (an index within its sequence)."""
    value = message
    for step in fields:
        match = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", step)
        value = getattr(value, match.group(1), None)
        if value is None:
            return False
        if match.group(2) is not None:
            if int(match.group(2)) >= len(value):
                return False
            value = value[int(match.group(2))]
    return True


def foxglove_missing(name: str, bag: dict[str, Any]) -> list[str]:
    paths, topics = foxglove_paths(name)
    missing = [t for t in topics if t not in bag]
    for path in paths:
        topic, _, fields = path.partition(".")
        if topic not in bag or not resolves(bag[topic], fields.split(".")):
            missing.append(path)
    return missing


def plotjuggler_missing(name: str, bag: dict[str, Any]) -> list[str]:
    root = ET.parse(LAYOUTS / name).getroot()
    snippets = {s.get("name") for s in root.iter("snippet")}
    missing = []
    for curve in (c.get("name") for c in root.iter("curve")):
        if curve in snippets:
            continue
        topic = next((t for t in sorted(bag, key=len, reverse=True)
                      if curve.startswith(t + "/")), None)
        if topic is None:
            missing.append(curve)
            continue
        rest = curve[len(topic) + 1:].split("/")
        message = bag[topic]
        names = list(getattr(message, "name", None) or [])
        if names and rest[0] in names:  # a JointState: /topic/<name>/field
            ok = resolves(message, [f"{rest[1]}[{names.index(rest[0])}]"])
        else:
            ok = not names and resolves(message, rest)
        if not ok:
            missing.append(curve)
    return missing


@pytest.mark.parametrize("pairs", sorted(FOR_PAIRS))
def test_each_layout_finds_every_path_it_names_in_a_bag_of_its_set_up(bags, pairs):
    bag = bags[pairs]
    foxglove, plotjuggler = FOR_PAIRS[pairs]
    assert not foxglove_missing(foxglove, bag)
    assert not plotjuggler_missing(plotjuggler, bag)
    # the 3D panel draws from the description and the frames the bag holds
    assert {"/flm/robot_description", "/tf", "/tf_static"} <= set(bag)


def test_a_two_pair_layout_on_a_one_pair_bag_names_what_it_lacks(bags):
    foxglove, plotjuggler = FOR_PAIRS[2]
    assert foxglove_missing(foxglove, bags[1]) == ["/flm/twin/cable_tensions.effort[2]",
                                                   "/flm/twin/cable_tensions.effort[3]"]
    assert plotjuggler_missing(plotjuggler, bags[1]) == [
        "/flm/twin/cable_tensions/pair2_pos/effort", "/flm/twin/cable_tensions/pair2_neg/effort"]
