"""The SROS2 policy: well-formed in the sros2 0.2.0 policy format, generated from the contract
(the committed file is the generator's output), every contract topic and service covered, and
only the hub nodes and the operator allowed near the commands. This environment has no sros2
and no DDS security libraries, so the keystore itself is not exercised here (README, security
section)."""

from __future__ import annotations

import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from flm_bringup.bringup import NodeSpec, plan
from flm_bringup.security_policy import OPERATOR, policy_xml
from flm_common import contract

POLICY = Path(__file__).parents[1] / "src/flm_bringup/security/flm.policy.xml"
#: the sros2 policy schema (0.2.0): element -> (allowed attributes, allowed children)
SCHEMA = {
    "policy": ({"version"}, {"enclaves"}),
    "enclaves": (set(), {"enclave"}),
    "enclave": ({"path"}, {"profiles"}),
    "profiles": ({"type"}, {"profile", "metadata"}),
    "profile": ({"ns", "node"}, {"topics", "services", "actions"}),
    "topics": ({"publish", "subscribe"}, {"topic"}),
    "services": ({"reply", "request"}, {"service"}),
    "actions": ({"call", "execute"}, {"action"}),
    "topic": (set(), set()), "service": (set(), set()), "action": (set(), set()),
}


def profiles() -> dict[str, dict[str, set[str]]]:
    """node -> rule (publish, subscribe, reply, request) -> names."""
    out: dict[str, dict[str, set[str]]] = {}
    for profile in ET.parse(POLICY).getroot().iter("profile"):
        rules = out.setdefault(profile.get("node"), {})
        for group in profile:
            for rule, value in group.attrib.items():
                assert value == "ALLOW"  # default deny: nothing else is needed
                rules.setdefault(rule, set()).update(e.text for e in group)
    return out


def test_the_committed_policy_is_the_generators_output():
    assert POLICY.read_text() == policy_xml(), "regenerate: flm security-policy --out " + \
        str(POLICY)


def test_flm_security_policy_prints_it():
    out = subprocess.run([shutil.which("flm"), "security-policy"], capture_output=True,
                         text=True, check=True, timeout=60).stdout
    assert out == POLICY.read_text()


def test_the_policy_is_well_formed_in_the_sros2_format():
    root = ET.parse(POLICY).getroot()
    assert root.tag == "policy" and root.get("version") == "0.2.0"
    for element in root.iter():
        attributes, children = SCHEMA[element.tag]
        assert set(element.attrib) <= attributes, element.tag
        assert {c.tag for c in element} <= children, element.tag
        if element.tag in ("topic", "service"):
            name = element.text or ""
            assert name and "*" not in name and " " not in name, name  # no wildcards
    paths = [e.get("path") for e in root.iter("enclave")]
    assert len(paths) == len(set(paths))
    for enclave in root.iter("enclave"):
        (profile,) = enclave.iter("profile")
        assert enclave.get("path") == f"{profile.get('ns')}/{profile.get('node')}"


def test_every_bringup_node_has_an_enclave():
    nodes = {n.executable for kind in ("rig", "twin") for n in plan(kind, description=True)}
    assert nodes <= set(profiles())


@pytest.mark.parametrize("topic", contract.TOPICS, ids=lambda t: t.name)
def test_every_contract_topic_is_covered(topic):
    p = profiles()
    publishers = [n for n, r in p.items() if topic.name in r.get("publish", set())]
    subscribers = [n for n, r in p.items() if topic.name in r.get("subscribe", set())]
    if topic.publishers != ("every node",):
        assert set(topic.publishers) <= set(publishers)
    assert set(topic.subscribers) <= set(subscribers)
    assert "recorder" in subscribers  # every contract topic can be recorded


@pytest.mark.parametrize("service", contract.SERVICES, ids=lambda s: s.name)
def test_only_the_hub_nodes_answer_and_only_the_operator_calls_the_hub(service):
    p = profiles()
    assert {n for n, r in p.items() if service.name in r.get("reply", set())} == \
        set(service.servers)
    assert {n for n, r in p.items() if service.name in r.get("request", set())} == {OPERATOR}


def test_only_the_operator_publishes_hub_trajectory_and_only_the_hub_nodes_take_it():
    p = profiles()
    name = contract.TOPIC_HUB_TRAJECTORY.name
    assert {n for n, r in p.items() if name in r.get("publish", set())} == {OPERATOR}
    assert {n for n, r in p.items() if name in r.get("subscribe", set())} == \
        {"hub_driver", "twin", "recorder"}
    assert name not in p["replay"].get("publish", set())  # a replay never commands the arm


def test_bringup_starts_each_node_in_its_enclave_when_security_is_on():
    spec = NodeSpec("flm_driver", "hub_driver", None)
    assert "--enclave" not in spec.command("flm")
    args = spec.command("lab1", secure=True)
    assert args[args.index("--enclave") + 1] == "/lab1/hub_driver"
    assert 'ns="/lab1"' in policy_xml("lab1")
