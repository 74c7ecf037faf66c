"""The interface contract of flm: topics, services, frames and executables.

The rig nodes (hub_driver, daq) and the twin all take names, types and QoS from here, and
docs/contract.md's interface table is generated from it (``flm contract --markdown``; a test
keeps the two equal). Names are relative so that a namespace (bringup uses ``/flm``) or a remap
works. Pure data: no rclpy import, so bag tools and tests can read it too.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CABLE_ANCHOR_OFFSET_M",
    "CABLE_COLOR_FULL_SCALE_N",
    "EXECUTABLES",
    "FRAMES",
    "FRAME_BASE",
    "FRAME_CABLE_HUB_NEG",
    "FRAME_CABLE_HUB_POS",
    "FRAME_CABLE_SECOND",
    "FRAME_CABLE_TIP",
    "FRAME_HUB",
    "FRAME_LASER_MID",
    "FRAME_LASER_TIP",
    "HUB_EFFORT_LIMIT_NM",
    "HUB_SERVERS",
    "JOINT_NAME",
    "LASER_MAX_RANGE_M",
    "LASER_MID_X_M",
    "LASER_MIN_RANGE_M",
    "LASER_STANDOFF_M",
    "LASER_TIP_X_M",
    "LINK_LENGTH_M",
    "LINK_THICKNESS_M",
    "LINK_WIDTH_M",
    "NAMESPACE",
    "QOS_COMMAND",
    "QOS_DIAGNOSTICS",
    "QOS_LATCHED",
    "QOS_SENSOR",
    "QOS_STATE",
    "RANGE_FIELD_OF_VIEW_RAD",
    "SECOND_PAIR_X_M",
    "SERVICES",
    "SERVICE_HUB_ENABLE",
    "SERVICE_HUB_MOVE",
    "SERVICE_HUB_REBOOT",
    "SERVICE_HUB_STOP",
    "TOPICS",
    "TOPIC_CLOCK",
    "TOPIC_DIAGNOSTICS",
    "TOPIC_HUB_MOVING",
    "TOPIC_HUB_REFERENCE",
    "TOPIC_HUB_RESULT",
    "TOPIC_HUB_SETPOINT_STREAM",
    "TOPIC_HUB_TRAJECTORY",
    "TOPIC_JOINT_STATES",
    "TOPIC_LASER_MID",
    "TOPIC_LASER_TIP",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "TOPIC_TRIGGER",
    "TOPIC_TWIN_CABLES",
    "TOPIC_TWIN_CURVE",
    "TOPIC_TWIN_TENSIONS",
    "TRIGGER_FALLING",
    "TRIGGER_RISING",
    "VIEW_TOPICS",
    "ExecutableSpec",
    "Frame",
    "QosSpec",
    "ServiceSpec",
    "TopicSpec",
    "contract_markdown",
]

#: The one joint of the rig, in JointState and JointTrajectory messages.
JOINT_NAME = "hub_joint"
#: Bringup's namespace.
NAMESPACE = "/flm"


@dataclass(frozen=True)
class Frame:
    """A coordinate frame of the contract: its name and what it is attached to."""

    name: str
    meaning: str


FRAME_BASE = Frame("base_link", "fixed to the servo housing; z up along the shaft axis (REP-103)")
FRAME_HUB = Frame("hub_link", "rotates with the hub (`hub_joint`, about z of base_link): origin "
                  "on the shaft axis, x along the undeflected link, z along the shaft; "
                  "deflection is +y")
FRAME_LASER_TIP = Frame("laser_tip", "tip laser on the rigid sensor arm at x = 0.5 m in hub_link, "
                        "y = -0.1 m (the standoff), beam (x axis) along +y of hub_link")
FRAME_LASER_MID = Frame("laser_mid", "mid-link laser at x = 0.3 m in hub_link, y = -0.1 m, beam "
                        "along +y")
FRAME_CABLE_HUB_POS = Frame("cable_hub_pos", "the cables' anchor on the hub at y = +0.07 m in "
                            "hub_link (the `pairN_pos` cables)")
FRAME_CABLE_HUB_NEG = Frame("cable_hub_neg", "the cables' anchor on the hub at y = -0.07 m in "
                            "hub_link (the `pairN_neg` cables)")
FRAME_CABLE_TIP = Frame("cable_tip", "the first pair's attachment on the undeflected link, at "
                        "x = 0.5 m in hub_link")
FRAME_CABLE_SECOND = Frame("cable_second", "the second pair's attachment on the undeflected "
                           "link, at x = 0.3 m in hub_link (the rig's default)")
FRAMES = (FRAME_BASE, FRAME_HUB, FRAME_LASER_TIP, FRAME_LASER_MID, FRAME_CABLE_HUB_POS,
          FRAME_CABLE_HUB_NEG, FRAME_CABLE_TIP, FRAME_CABLE_SECOND)

#: The link, the steel strip [m]: length x width x thickness (the robot description's box).
LINK_LENGTH_M = 0.500
LINK_WIDTH_M = 0.030
LINK_THICKNESS_M = 0.0015
#: Where the lasers measure along the undeflected link [m] (x in hub_link).
LASER_TIP_X_M = 0.500
LASER_MID_X_M = 0.300
#: The cables' anchors on the hub [m] off the shaft axis (+-y in hub_link), and the second
#: pair's attachment on the link [m] (x in hub_link; the first pair's is the tip).
CABLE_ANCHOR_OFFSET_M = 0.070
SECOND_PAIR_X_M = 0.300
#: The H54-100-S500-R's continuous torque [N m] (e-manual): the robot description's effort limit.
HUB_EFFORT_LIMIT_NM = 25.3
#: The tension [N] the twin's cable marker draws full red (green: slack).
CABLE_COLOR_FULL_SCALE_N = 10.0

#: Distance [m] from each laser's reference to the undeflected link: the ILD1402-100's mid-range.
LASER_STANDOFF_M = 0.100
#: The ILD1402-100's measuring range [m]: 50 mm + 100 mm span.
LASER_MIN_RANGE_M = 0.050
LASER_MAX_RANGE_M = 0.150
#: Sources of the two trigger edges (sensor_msgs/TimeReference.source).
TRIGGER_RISING = "rising"
TRIGGER_FALLING = "falling"


@dataclass(frozen=True)
class QosSpec:
    """The QoS of a contract topic, without rclpy (converted by flm_common.ros_qos)."""

    depth: int
    reliable: bool = True
    transient_local: bool = False

    def describe(self) -> str:
        """The profile in words, as the contract table prints it."""
        words = ["reliable" if self.reliable else "best effort"]
        if self.transient_local:
            words.append("transient local")
        words.append(f"depth {self.depth}")
        return ", ".join(words)


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract: name, type, publishers, rate, QoS, frame, units and meaning."""

    name: str
    msg_type: str
    publishers: tuple[str, ...]
    rate: str
    qos: QosSpec
    content: str
    subscribers: tuple[str, ...] = ()


#: A 1 kHz channel keeps a second of history so a briefly slow subscriber loses nothing.
QOS_SENSOR = QosSpec(depth=1000)
QOS_STATE = QosSpec(depth=1000)
QOS_COMMAND = QosSpec(depth=10)
QOS_LATCHED = QosSpec(depth=10, transient_local=True)
QOS_DIAGNOSTICS = QosSpec(depth=10)
#: a control stream: the hub joins each setpoint to the one before (a correction must not jump),
#: so a subscriber briefly late must still get every one, in order (100 ms of them at 500 Hz;
#: with depth 1 a hub_driver 15 ms late to its first callback took the seventh, a jump from
#: none, and never joined the stream); a stale one is refused anyway
QOS_STREAM = QosSpec(depth=50)

TOPIC_JOINT_STATES = TopicSpec(
    "joint_states", "sensor_msgs/msg/JointState", ("hub_driver", "twin"),
    "control rate (default 250 Hz)", QOS_STATE,
    f"joint `{JOINT_NAME}`: position rad, velocity rad/s, effort N m (motor torque); stamp = "
    "when the servo was read")
TOPIC_HUB_REFERENCE = TopicSpec(
    "hub/reference", "sensor_msgs/msg/JointState", ("hub_driver", "twin"),
    "control rate while moving", QOS_STATE,
    f"joint `{JOINT_NAME}`: commanded angle rad, rate rad/s, effort = commanded acceleration "
    "rad/s^2; stamp = when the setpoint was sent")
TOPIC_HUB_TRAJECTORY = TopicSpec(
    "hub/trajectory", "trajectory_msgs/msg/JointTrajectory", (), "on command", QOS_COMMAND,
    f"joint `{JOINT_NAME}`; exactly one point: positions[0] = target angle rad, "
    "time_from_start = duration of a 3-4-5 move from the present angle",
    subscribers=("hub_driver", "twin"))
TOPIC_HUB_SETPOINT_STREAM = TopicSpec(
    "hub/setpoint_stream", "trajectory_msgs/msg/JointTrajectory", ("vibration_controller",),
    "500 Hz during a controlled move", QOS_STREAM,
    f"joint `{JOINT_NAME}`; exactly one point: positions/velocities/accelerations[0] = the hub's "
    "corrected setpoint (rad, rad/s, rad/s^2) from time_from_start = the move time it is for "
    "(since the move's first setpoint, as on hub/reference); header.stamp = the laser sample it "
    "was computed from. Taken only during a controlled move (`stream.enabled`); refused and "
    "counted: malformed, stale, out of limits, beyond `stream.max_correction_deg`",
    subscribers=("hub_driver", "twin"))
TOPIC_HUB_MOVING = TopicSpec(
    "hub/moving", "std_msgs/msg/Bool", ("hub_driver", "twin"), "on change", QOS_LATCHED,
    "true from the first setpoint of a move to its last")
TOPIC_HUB_RESULT = TopicSpec(
    "hub/result", "diagnostic_msgs/msg/DiagnosticArray", ("hub_driver", "twin"), "per request",
    QOS_LATCHED,
    "each request's outcome (hub/move, hub/enable, hub/stop, hub/reboot, hub/trajectory), as "
    "its service answers it: header.stamp = when answered; one status: name = the request "
    "(`hub/enable true`), level OK = accepted / WARN = refused, message = the answer "
    "(`accepted: 0.000 -> 45.000 deg in 1 s`), hardware_id = the node. A client that lost a "
    "service's answer, or sent hub/trajectory, reads it here")
TOPIC_LASER_TIP = TopicSpec(
    "laser/tip", "sensor_msgs/msg/Range", ("daq", "twin"), "1 kHz", QOS_SENSOR,
    "range m from laser_tip to the link, REP-117: NaN = sensor error, -inf/+inf = below/above "
    "range; stamp = when measured (the DAQ's sample time - the lasers' output lag); deflection "
    "= range - range before the move")
TOPIC_LASER_MID = TopicSpec(
    "laser/mid", "sensor_msgs/msg/Range", ("daq", "twin"), "1 kHz", QOS_SENSOR,
    "as laser/tip, frame laser_mid")
TOPIC_TRIGGER = TopicSpec(
    "trigger", "sensor_msgs/msg/TimeReference", ("daq", "twin"), "on edge", QOS_LATCHED,
    f"one message per edge of the servo's trigger output; source = `{TRIGGER_RISING}` or "
    f"`{TRIGGER_FALLING}`; header.stamp = time_ref = the edge's time (DAQ: half a sample "
    "before the first sample at the new level, +-half a sample)")
#: A frame of the twin's: the laser's beam axis (sensor_msgs/Range's x axis convention).
RANGE_FIELD_OF_VIEW_RAD = 0.002
TOPIC_DIAGNOSTICS = TopicSpec(
    "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", ("every node",), "1 Hz",
    QOS_DIAGNOSTICS, "health of each node (absolute name, as diagnostic_aggregator expects)")

#: Topics only the twin has (a lab user's view into the simulation).
TOPIC_TWIN_CURVE = TopicSpec(
    "twin/deflection_curve", "visualization_msgs/msg/Marker", ("twin",), "~30 Hz", QOS_STATE,
    "twin only: the link's deflection curve as a LINE_STRIP in hub_link (m), for RViz")
TOPIC_TWIN_TENSIONS = TopicSpec(
    "twin/cable_tensions", "sensor_msgs/msg/JointState", ("twin",), "control rate", QOS_STATE,
    "twin only: name = cable (pair1_pos, pair1_neg, ...), effort = tension N")
TOPIC_TWIN_CABLES = TopicSpec(
    "twin/cables", "visualization_msgs/msg/Marker", ("twin",), "~30 Hz", QOS_STATE,
    "twin only: each mounted cable as a LINE_LIST segment in hub_link (m), from its hub anchor "
    "to its attachment on the deflected link, colored by tension (green slack, red at "
    "CABLE_COLOR_FULL_SCALE_N = 10 N), for RViz")
TOPIC_CLOCK = TopicSpec(
    "/clock", "rosgraph_msgs/msg/Clock", ("twin",), "per 1 ms of sim time",
    QosSpec(depth=10, reliable=False),
    "twin only, when `speed` != 1: the simulation clock for `use_sim_time` users")

TOPICS = (TOPIC_JOINT_STATES, TOPIC_HUB_REFERENCE, TOPIC_HUB_TRAJECTORY,
          TOPIC_HUB_SETPOINT_STREAM, TOPIC_HUB_MOVING, TOPIC_HUB_RESULT, TOPIC_LASER_TIP,
          TOPIC_LASER_MID, TOPIC_TRIGGER, TOPIC_DIAGNOSTICS, TOPIC_TWIN_CURVE,
          TOPIC_TWIN_TENSIONS, TOPIC_TWIN_CABLES, TOPIC_CLOCK)

#: What a viewer needs beside the contract's topics to draw the rig, as robot_state_publisher
#: publishes it on the lab PC; every flm bag holds it too (the recorder and the twin's batch
#: bags write it: flm_common.bag.frames), so that a bag opens in Foxglove with the 3D panel
#: whole. Not subscribed by the recorder: it is written from the URDF and the joint states.
TOPIC_ROBOT_DESCRIPTION = TopicSpec(
    "robot_description", "std_msgs/msg/String", ("robot_state_publisher", "bags"), "once",
    QOS_LATCHED, "the URDF (flm_common.robot_description); in a bag once, at its start")
TOPIC_TF_STATIC = TopicSpec(
    "/tf_static", "tf2_msgs/msg/TFMessage", ("robot_state_publisher", "bags"), "once",
    QOS_LATCHED, "the URDF's fixed frames (lasers, cable anchors) in hub_link; in a bag once, "
    "at its start")
TOPIC_TF = TopicSpec(
    "/tf", "tf2_msgs/msg/TFMessage", ("robot_state_publisher", "bags"),
    "joint_states' rate (bags: at most 50 Hz)", QOS_STATE,
    f"`{JOINT_NAME}`: base_link -> hub_link at the joint state's angle and stamp")
VIEW_TOPICS = (TOPIC_ROBOT_DESCRIPTION, TOPIC_TF_STATIC, TOPIC_TF)


@dataclass(frozen=True)
class ServiceSpec:
    """One service of the contract: name, type, servers and what it does."""

    name: str
    srv_type: str
    servers: tuple[str, ...]
    meaning: str


HUB_SERVERS = ("hub_driver", "twin")
SERVICE_HUB_MOVE = ServiceSpec(
    "hub/move", "std_srvs/srv/Trigger", HUB_SERVERS,
    "run the 3-4-5 move set in parameters `move.target_deg`, `move.duration_s` (shaped by "
    "`move.shaper`)")
SERVICE_HUB_ENABLE = ServiceSpec(
    "hub/enable", "std_srvs/srv/SetBool", HUB_SERVERS,
    "true: arm (torque on, moves accepted); false: disarm (torque off); nodes start disarmed "
    "and any fault disarms")
SERVICE_HUB_STOP = ServiceSpec(
    "hub/stop", "std_srvs/srv/Trigger", HUB_SERVERS,
    "abort a move at once and hold the present angle")
SERVICE_HUB_REBOOT = ServiceSpec(
    "hub/reboot", "std_srvs/srv/Trigger", HUB_SERVERS,
    "reboot the servo to clear a hardware error")
SERVICES = (SERVICE_HUB_MOVE, SERVICE_HUB_ENABLE, SERVICE_HUB_STOP, SERVICE_HUB_REBOOT)


@dataclass(frozen=True)
class ExecutableSpec:
    """One executable of the contract: its name, package and role."""

    name: str
    package: str
    role: str
    #: The issue that adds it, while it is not installed yet; None once it ships.
    planned_in: int | None = None


EXECUTABLES = (
    ExecutableSpec("hub_driver", "flm_driver", "lifecycle node: the H54 servo over RS485"),
    ExecutableSpec("daq", "flm_sensors", "lifecycle node: the two lasers and the trigger"),
    ExecutableSpec("twin", "flm_sim", "the simulated rig on the same topics"),
    ExecutableSpec("vibration_controller", "flm_sim", "lifecycle node: LQG vibration control "
                   "from the lasers, streams the hub's setpoints (docs/control.md)"),
    ExecutableSpec("recorder", "flm_analysis", "records the contract topics to a bag"),
    ExecutableSpec("replay", "flm_analysis", "publishes a bag with its original timing"),
    ExecutableSpec("compare", "flm_analysis", "compares live runs, move by move (flm compare: "
                   "recorded ones)"),
    ExecutableSpec("flm", "flm_analysis", "offline command line: contract, modes, attach, "
                   "buckling, calibrate, linearize, shape, identify, control, study, sweep, "
                   "simulate, demo, compare, info, reindex, bringup, emulate, move, view"),
)


def contract_markdown() -> str:
    """docs/contract.md's interface table, generated so that the page cannot drift from the code."""
    lines = ["| topic | type | published by | rate | QoS | content, units, frames |",
             "|---|---|---|---|---|---|"]
    for t in TOPICS:
        by = ", ".join(t.publishers) if t.publishers else "(subscribed by " + ", ".join(
            t.subscribers) + ")"
        lines.append(f"| `{t.name}` | {t.msg_type} | {by} | {t.rate} | {t.qos.describe()} | "
                     f"{t.content} |")
    lines += ["", "| service | type | served by | what it does |", "|---|---|---|---|"]
    for s in SERVICES:
        lines.append(f"| `{s.name}` | {s.srv_type} | {', '.join(s.servers)} | {s.meaning} |")
    lines += ["", "| frame | meaning |", "|---|---|"]
    for f in FRAMES:
        lines.append(f"| `{f.name}` | {f.meaning} |")
    lines += ["", "| executable | package | role | status |", "|---|---|---|---|"]
    for e in EXECUTABLES:
        status = "available" if e.planned_in is None else "planned"
        lines.append(f"| `{e.name}` | {e.package} | {e.role} | {status} |")
    return "\n".join(lines) + "\n"
