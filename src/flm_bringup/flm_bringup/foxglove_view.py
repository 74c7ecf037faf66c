"""``flm view``'s server, without rclpy: the contract's topics as Foxglove channels (their CDR
bytes as they are, each with its ros2msg schema, so Foxglove decodes them like any ROS 2
source), the robot description on ``<ns>/robot_description`` and the frames on ``/tf`` (the
hub's angle from joint_states, the fixed frames of the URDF), served over the Foxglove
WebSocket protocol by foxglove-sdk. A source (the live graph in flm_bringup.view_command, or
a bag: :func:`play_bag`) hands it messages. Closed by default: it binds 127.0.0.1.

:meth:`FoxgloveView.log` is on the 1 kHz path: it hands the bytes on and counts them, nothing
more. The hub's frame is decoded from the newest joint state by a thread of its own at most
``TF_RATE_HZ`` times a second (a viewer draws at 60 Hz; decoding each 1 kHz message in the
subscription's callback is what made the view fall behind on a busy machine). A client whose
outbox of ``BACKLOG`` messages fills loses the oldest (foxglove-sdk's policy): the view counts
each such event and says so (:class:`SlowClients`)."""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

from flm_common import contract
from flm_common.bag.reader import Bag
from flm_common.bag.topics import typestore
from flm_common.clock import Clock
from flm_common.robot_description import fixed_frames, urdf

__all__ = ["BACKLOG", "LOCALHOST", "SUBSCRIBE_GRACE_S", "TF_RATE_HZ", "VIEWED", "FoxgloveView",
           "SlowClients", "play_bag", "served_name"]

LOCALHOST = "127.0.0.1"
#: messages foxglove-sdk may hold per client before it drops the oldest
BACKLOG = 1 << 20
#: at most this many hub frames a second on /tf (the newest joint state's angle)
TF_RATE_HZ = 50.0
#: foxglove-sdk's logger that reports a client whose outbox is full (pyo3-log's name for the
#: Rust module websocket::connected_client::send_lossy)
_SEND_LOSSY_LOGGER = "foxglove.websocket.connected_client.send_lossy"
#: what the view serves: every contract topic but the command topic and the sim clock
VIEWED = tuple(t for t in contract.TOPICS
               if t not in (contract.TOPIC_HUB_TRAJECTORY, contract.TOPIC_CLOCK))


def served_name(topic: str, namespace: str) -> str:
    """A contract topic's fully qualified name in ``namespace`` (``/diagnostics`` stays)."""
    if topic.startswith("/"):
        return topic
    ns = namespace.strip("/")
    return f"/{ns}/{topic}" if ns else f"/{topic}"


def _quaternion_z(angle: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)


class SlowClients(logging.Handler):
    """Counts the clients that fell behind, from foxglove-sdk's own report (its data-plane
    outbox for a client full: from then on the oldest messages are dropped for that client;
    the SDK reports it once per episode, not per message), and hands each report to
    ``say``."""

    def __init__(self, say: Callable[[str], None]) -> None:
        super().__init__(logging.INFO)
        self.say = say
        self.events: Counter[str] = Counter()

    def emit(self, record: logging.LogRecord) -> None:
        """Count the SDK's "outbox full" reports of slow clients and pass each on as a warning."""
        text = record.getMessage()
        if "full" not in text:
            return
        client = text.removeprefix("outbox for client ").removesuffix(" full")
        self.events[client] += 1
        self.say(f"client {client} is not keeping up: its outbox of {BACKLOG} messages is "
                 "full, the oldest are dropped for it")


class FoxgloveView:
    """The server and its channels; :meth:`log` takes one message of a contract topic."""

    def __init__(self, namespace: str = contract.NAMESPACE, host: str = LOCALHOST,
                 port: int = 8765, say: Callable[[str], None] = lambda text: None) -> None:
        import foxglove
        from foxglove.channels import FrameTransformsChannel

        self.namespace = namespace
        #: messages handed to the server, by contract topic
        self.served: Counter[str] = Counter()
        self.slow_clients = SlowClients(say)
        sdk_log = logging.getLogger(_SEND_LOSSY_LOGGER)
        sdk_log.addHandler(self.slow_clients)
        sdk_log.setLevel(logging.INFO)
        self._lock = threading.Lock()
        store = typestore()
        self._store = store
        self.description_topic = served_name("robot_description", namespace)
        #: set at a client's first subscription (a bag waits for it before it plays)
        self.subscribed = threading.Event()
        # a bag served at once is thousands of messages in a moment: room for them all, where
        # the default backlog would drop the oldest
        self.server = foxglove.start_server(name="flm", host=host, port=port,
                                            server_listener=_listener(self),
                                            message_backlog_size=BACKLOG)
        self.channels: dict[str, Any] = {}
        for spec in VIEWED:
            msgdef, _ = store.generate_msgdef(spec.msg_type, ros_version=2)
            name = served_name(spec.name, namespace)
            self.channels[spec.name] = foxglove.Channel(
                name, message_encoding="cdr",
                schema=foxglove.Schema(name=spec.msg_type, encoding="ros2msg",
                                       data=msgdef.encode()))
        string_def, _ = store.generate_msgdef("std_msgs/msg/String", ros_version=2)
        self.description = foxglove.Channel(
            self.description_topic, message_encoding="cdr",
            schema=foxglove.Schema(name="std_msgs/msg/String", encoding="ros2msg",
                                   data=string_def.encode()))
        self._description_cdr = bytes(store.serialize_cdr(
            store.types["std_msgs/msg/String"](data=urdf()), "std_msgs/msg/String"))
        self.tf = FrameTransformsChannel("/tf")
        # the newest joint state, for the hub's frame: (CDR bytes, log time)
        self._newest_joint_state: tuple[bytes, int] | None = None
        self._joint_state_due = threading.Event()
        self._closing = threading.Event()
        self._hub_frames = threading.Thread(target=self._draw_hub_frames, name="hub_frames",
                                            daemon=True)
        self._hub_frames.start()

    @property
    def port(self) -> int:
        """The WebSocket port the server listens on."""
        return int(self.server.port)

    @property
    def messages(self) -> int:
        """Messages handed to the server, all topics."""
        return sum(self.served.values())

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """One message of contract topic ``topic`` (its CDR bytes), at ``log_time_ns``."""
        channel = self.channels.get(topic)
        if channel is None:
            return
        channel.log(data, log_time=log_time_ns)
        self.served[topic] += 1
        if topic == contract.TOPIC_JOINT_STATES.name:
            self._newest_joint_state = (data, log_time_ns)  # one reference: atomic
            self._joint_state_due.set()

    def _draw_hub_frames(self) -> None:
        """The hub's frame from the newest joint state, at most ``TF_RATE_HZ`` a second."""
        drawn: tuple[bytes, int] | None = None
        while not self._closing.is_set():
            self._joint_state_due.wait(0.5)
            self._joint_state_due.clear()
            newest = self._newest_joint_state
            if newest is None or newest is drawn:
                continue
            drawn = newest
            data, log_time_ns = newest
            msg = self._store.deserialize_cdr(data, contract.TOPIC_JOINT_STATES.msg_type)
            if len(msg.position):
                self._log_hub(float(msg.position[0]), msg.header.stamp, log_time_ns)
            self._closing.wait(1.0 / TF_RATE_HZ)

    def _log_hub(self, angle: float, stamp: Any, log_time_ns: int) -> None:
        from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp

        x, y, z, w = _quaternion_z(angle)
        self.tf.log(FrameTransforms(transforms=[FrameTransform(
            timestamp=Timestamp(stamp.sec, stamp.nanosec),
            parent_frame_id=contract.FRAME_BASE.name, child_frame_id=contract.FRAME_HUB.name,
            rotation=Quaternion(x=x, y=y, z=z, w=w))]), log_time=log_time_ns)

    def publish_static(self, log_time_ns: int = 0) -> None:
        """The robot description and the fixed frames: at start and for each new subscriber
        (a late client gets them too)."""
        from foxglove.messages import (
            FrameTransform,
            FrameTransforms,
            Quaternion,
            Timestamp,
            Vector3,
        )

        with self._lock:
            self.description.log(self._description_cdr, log_time=log_time_ns or None)
            stamp = Timestamp(log_time_ns // 10**9, log_time_ns % 10**9)
            transforms = []
            for frame in fixed_frames():
                x, y, z, w = _quaternion_z(frame.yaw)
                transforms.append(FrameTransform(
                    timestamp=stamp, parent_frame_id=frame.parent, child_frame_id=frame.name,
                    translation=Vector3(x=frame.xyz[0], y=frame.xyz[1], z=frame.xyz[2]),
                    rotation=Quaternion(x=x, y=y, z=z, w=w)))
            self.tf.log(FrameTransforms(transforms=transforms), log_time=log_time_ns or None)

    def close(self) -> None:
        """Stop serving (the hub frames' thread with it)."""
        self._closing.set()
        self._joint_state_due.set()
        self._hub_frames.join(timeout=2.0)
        logging.getLogger(_SEND_LOSSY_LOGGER).removeHandler(self.slow_clients)
        self.server.stop()


def _listener(view: FoxgloveView) -> Any:
    """foxglove-sdk's ServerListener: a new subscription to the description or /tf gets the
    static part again."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            view.subscribed.set()
            if channel.topic in ("/tf", view.description_topic):
                threading.Thread(target=view.publish_static, daemon=True).start()

    return Listener()


#: after a client's first subscription, how long its others may take to arrive [s]
SUBSCRIBE_GRACE_S = 0.5


def play_bag(view: FoxgloveView, bag: Bag, clock: Clock, speed: float = 1.0,
             running: Callable[[], bool] = lambda: True) -> int:
    """Serve a bag's contract topics at ``speed`` x their recorded pace (0: at once), from
    when a client has subscribed (so that it sees the run from its start); the messages
    served. BagError: the bag cannot be read."""
    timeline: list[tuple[int, str, bytes]] = []
    for spec in VIEWED:
        if spec.name not in bag.topics:
            continue
        times, rows = bag.raw(spec.name)
        timeline += [(int(t), spec.name, bytes(d)) for t, d in zip(times, rows, strict=True)]
    timeline.sort(key=lambda item: item[0])
    if not timeline:
        return 0
    while not view.subscribed.wait(0.1):
        if not running():
            return 0
    clock.sleep(SUBSCRIBE_GRACE_S)
    first = timeline[0][0]
    start = clock.monotonic()
    served = 0
    for t, topic, message in timeline:
        if not running():
            break
        if speed > 0.0:
            due = start + (t - first) * 1e-9 / speed
            wait = due - clock.monotonic()
            if wait > 0:
                clock.sleep(wait)
        view.log(topic, message, t)
        served += 1
    return served
