"""The SROS2 access-control policy of the rig's nodes, generated from the interface contract
(flm_common.contract) so that it cannot drift from it. Pure (xml.etree).

One enclave per node, ``/flm/<node>``, each allowed exactly what the contract gives it: the
topics it publishes and subscribes, the services it serves or calls, and the ROS plumbing every
node needs (rosout, parameter events and services, type descriptions; lifecycle services for
the hardware nodes). Only the hub nodes (hub_driver, twin) take hub/trajectory and answer the
hub services, and only the operator's enclave (``flm move``'s node) may publish hub/trajectory
and call them: any other identity, signed by the keystore or not, cannot move the arm. A replay
republishes what it recorded but never a command. ``src/flm_bringup/security/flm.policy.xml``
is this module's output (``flm security-policy``; a test checks they are equal).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from flm_common import contract

__all__ = [
    "COMMAND_TOPICS",
    "HUB_NODES",
    "LIFECYCLE_NODES",
    "LIFECYCLE_PUBLISH",
    "LIFECYCLE_REPLY",
    "NAMESPACE",
    "NODE_PUBLISH",
    "NODE_REPLY",
    "NODE_SUBSCRIBE",
    "OPERATOR",
    "POLICY_VERSION",
    "ROBOT_STATE_PUBLISHER",
    "VIEWER",
    "Rights",
    "enclave_path",
    "policy_xml",
    "rights",
    "security_enabled",
]

NAMESPACE = "/flm"
POLICY_VERSION = "0.2.0"
#: the node ``flm move`` creates: the operator's identity
OPERATOR = "flm_move"
#: the node ``flm view`` creates (it only listens)
VIEWER = "flm_view"
#: ROS's node the bringups start when installed: joint_states and the URDF to TF
ROBOT_STATE_PUBLISHER = "robot_state_publisher"
HUB_NODES = contract.HUB_SERVERS
LIFECYCLE_NODES = ("hub_driver", "daq", "vibration_controller")
#: topics that move the arm: no replay or viewer publishes them
COMMAND_TOPICS = (contract.TOPIC_HUB_TRAJECTORY.name, contract.TOPIC_HUB_SETPOINT_STREAM.name)
#: what the vibration controller listens to
CONTROLLER_INPUTS = (contract.TOPIC_LASER_TIP.name, contract.TOPIC_LASER_MID.name,
                     contract.TOPIC_JOINT_STATES.name, contract.TOPIC_HUB_REFERENCE.name,
                     contract.TOPIC_HUB_MOVING.name, contract.TOPIC_HUB_RESULT.name)

#: what every rclpy node offers and uses
NODE_PUBLISH = ("/rosout", "/parameter_events")
NODE_SUBSCRIBE = ("/parameter_events",)
NODE_REPLY = ("~/describe_parameters", "~/get_parameter_types", "~/get_parameters",
              "~/list_parameters", "~/set_parameters", "~/set_parameters_atomically",
              "~/get_type_description")
LIFECYCLE_REPLY = ("~/change_state", "~/get_state", "~/get_available_states",
                   "~/get_available_transitions", "~/get_transition_graph")
LIFECYCLE_PUBLISH = ("~/transition_event",)


@dataclass
class Rights:
    """What one node may do under SROS2: the topics it publishes and subscribes, the services it
    answers and requests."""

    publish: set[str] = field(default_factory=set)
    subscribe: set[str] = field(default_factory=set)
    reply: set[str] = field(default_factory=set)
    request: set[str] = field(default_factory=set)


def rights() -> dict[str, Rights]:
    """Each node's rights, by node name."""
    nodes = ("hub_driver", "daq", "twin", "vibration_controller", "recorder", "replay",
             "compare", OPERATOR, VIEWER, ROBOT_STATE_PUBLISHER)
    out = {n: Rights(set(NODE_PUBLISH), set(NODE_SUBSCRIBE), set(NODE_REPLY)) for n in nodes}
    for n in LIFECYCLE_NODES:
        out[n].reply |= set(LIFECYCLE_REPLY)
        out[n].publish |= set(LIFECYCLE_PUBLISH)
    data_topics = [t.name for t in contract.TOPICS if t.name not in COMMAND_TOPICS]
    for topic in contract.TOPICS:
        publishers = nodes if topic.publishers == ("every node",) else topic.publishers
        for n in publishers:
            out[n].publish.add(topic.name)
        for n in topic.subscribers:
            out[n].subscribe.add(topic.name)
    for service in contract.SERVICES:
        for n in service.servers:
            out[n].reply.add(service.name)
        out[OPERATOR].request.add(service.name)
    out[OPERATOR].publish.add(contract.TOPIC_HUB_TRAJECTORY.name)
    out["vibration_controller"].subscribe |= set(CONTROLLER_INPUTS)
    # /rosout: the hub's answer to a hub/trajectory (a topic has no reply) is its log line
    out[OPERATOR].subscribe |= {contract.TOPIC_HUB_MOVING.name, contract.TOPIC_DIAGNOSTICS.name,
                                "/rosout"}
    out["recorder"].subscribe |= {t.name for t in contract.TOPICS}  # it records commands too
    out["compare"].subscribe |= set(data_topics)
    out[VIEWER].subscribe |= set(data_topics)
    out[ROBOT_STATE_PUBLISHER].subscribe.add(contract.TOPIC_JOINT_STATES.name)
    out[ROBOT_STATE_PUBLISHER].publish |= {"robot_description", "/tf", "/tf_static"}
    out["replay"].publish |= set(data_topics)  # what was recorded, never a command
    return out


def enclave_path(node: str, namespace: str = NAMESPACE) -> str:
    """The enclave of a node of a bringup in ``namespace``."""
    return f"/{namespace.strip('/')}/{node}"


def security_enabled(env: dict[str, str]) -> bool:
    """SROS2 is on (ROS_SECURITY_ENABLE=true): nodes must then be started in their enclaves."""
    return env.get("ROS_SECURITY_ENABLE", "").lower() == "true"


def policy_xml(namespace: str = NAMESPACE) -> str:
    """The policy file's text for a bringup in ``namespace``."""
    namespace = "/" + namespace.strip("/")
    root = ET.Element("policy", version=POLICY_VERSION)
    enclaves = ET.SubElement(root, "enclaves")
    for node, r in rights().items():
        enclave = ET.SubElement(enclaves, "enclave", path=enclave_path(node, namespace))
        profile = ET.SubElement(ET.SubElement(enclave, "profiles"), "profile", ns=namespace,
                                node=node)
        for tag, item, rule, names in (("topics", "topic", "publish", r.publish),
                                       ("topics", "topic", "subscribe", r.subscribe),
                                       ("services", "service", "reply", r.reply),
                                       ("services", "service", "request", r.request)):
            if not names:
                continue
            group = ET.SubElement(profile, tag, {rule: "ALLOW"})
            for name in sorted(names):
                ET.SubElement(group, item).text = name
    ET.indent(root, "  ")
    header = ('<?xml version="1.0" encoding="UTF-8"?>\n'
              "<!-- Generated by `flm security-policy` from flm_common/contract.py: do not edit "
              "by hand. -->\n")
    return header + ET.tostring(root, encoding="unicode") + "\n"
