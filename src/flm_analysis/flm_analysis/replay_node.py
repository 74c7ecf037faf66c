"""`replay`: a bag's topics published with their original timing and stamps (the serialized
messages as recorded), so that live tools cannot tell it from the rig: a rate factor, loop,
topic selection and remapping, a start offset, and optionally /clock (the bag's time) for
``use_sim_time`` users. One thread paces the messages on the monotonic clock; the node exits
when the bag ends (unless it loops).

Names: in the root namespace a topic goes out under the name it was recorded with, as
``ros2 bag play`` does (``/flm/laser/tip``). Started in a namespace of its own
(``--ros-args -r __ns:=/rig2``), replay publishes the contract's topics under that namespace
(``/rig2/laser/tip``), whatever namespace they were recorded in."""

from __future__ import annotations

import threading
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from flm_common import contract
from flm_common.bag.reader import BagError, open_bag
from flm_common.clock import SYSTEM_CLOCK
from flm_common.clock import Clock as HostClock
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import Param, ParameterError, check_values
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import message_class, qos_profile
from flm_common.stamps import from_ns

__all__ = ["PARAMETERS", "ReplayNode", "main"]

PARAMETERS: tuple[Param, ...] = (
    Param("bag", "", "the bag to replay (folder or .mcap file)"),
    Param("rate", 1.0, "replay speed: 2 = twice as fast", 0.01, 100.0),
    Param("loop", False, "start again at the end"),
    Param("topics", [""], "topics to replay; [''] = all"),
    Param("remap", [""], "FROM:=TO pairs, e.g. laser/tip:=rig/laser/tip"),
    Param("start_offset_s", 0.0, "skip this much of the bag's beginning [s]", 0.0, 1e6),
    Param("clock", False, "publish /clock with the bag's time"),
    Param("exit_at_end", True, "end the node when the bag has been replayed"),
    Param("delay_s", 1.0, "wall time before the first message, so that subscribers have "
          "matched the new publishers [s]", 0.0, 60.0),
    Param("wait_for_subscribers_s", 0.0, "before that, wait up to this long until every "
          "replayed topic has a subscriber (a recorder, say), but the viewers' description "
          "and frames, which a recorder makes itself [s]", 0.0, 600.0),
)


class ReplayNode(Node):
    """The ``replay`` node: a bag's messages republished under this node's namespace at their
    recorded pace (or faster)."""

    def __init__(self, clock: HostClock = SYSTEM_CLOCK, **kwargs: Any) -> None:
        """``clock`` paces the messages (tests pass a simulated one); ``kwargs`` go to rclpy's
        Node."""
        super().__init__("replay", **kwargs)
        self.clock = clock
        try:
            self.values = check_values(PARAMETERS, declare_parameters(self, PARAMETERS),
                                       "replay")
            if not self.values["bag"]:
                raise ParameterError("bag: give the bag to replay (-p bag:=PATH)")
            self.bag = open_bag(self.values["bag"])
            self.topics = self._topics()
            remap = self._remap()
        except (ParameterError, BagError) as exc:
            raise StartupError(str(exc)) from exc
        specs = {t.name: t for t in contract.TOPICS}
        self.pubs = {}
        for topic in self.topics:
            name = self._contract_name(topic)
            qos = qos_profile(specs[name]) if name in specs else QoSProfile(depth=100)
            out = name if name in specs and (self.get_namespace() != "/" or
                                             not topic.startswith("/")) else topic
            out = remap.get(topic, remap.get(name, out))
            self.pubs[topic] = self.create_publisher(message_class(self.bag.topics[topic]),
                                                     out, qos)
        self.clock_pub = (self.create_publisher(Clock, "/clock", 10)
                          if self.values["clock"] else None)
        self.done = threading.Event()
        self._running = True
        self.published = 0
        self._thread = threading.Thread(target=self._play, name="replay", daemon=True)
        self._thread.start()

    def _topics(self) -> list[str]:
        """The bag's topics to replay, by their recorded names."""
        stored = sorted(t for t in self.bag.topics if t not in self.bag.aliases)
        wanted = [t for t in self.values["topics"] if t]
        if not wanted:
            # the description and frames a bag holds for viewers (tf2_msgs) where this
            # Python has their types (a full Jazzy install), else said and left out
            playable = [t for t in stored if _loadable(self.bag.topics[t])]
            if skipped := sorted(set(stored) - set(playable)):
                self.get_logger().info(f"not replayed, their message types are not "
                                       f"installed here: {', '.join(skipped)}")
            return playable
        missing = [t for t in wanted if t not in self.bag.topics]
        if missing:
            raise ParameterError(f"topics {missing} are not in {self.bag.path} (it has "
                                 f"{stored})")
        return [self.bag.aliases.get(t, t) for t in wanted]

    def _contract_name(self, topic: str) -> str:
        """The contract's name of a recorded topic (``/flm/laser/tip`` -> ``laser/tip``)."""
        return next((alias for alias, real in self.bag.aliases.items() if real == topic),
                    topic)

    def _remap(self) -> dict[str, str]:
        out = {}
        for item in (r for r in self.values["remap"] if r):
            source, sep, target = item.partition(":=")
            if not sep or not source or not target:
                raise ParameterError(f"remap {item!r} is not FROM:=TO")
            out[source] = target
        return out

    def _play(self) -> None:
        rate = float(self.values["rate"])
        offset = round(float(self.values["start_offset_s"]) * 1e9)
        clock = self.clock
        deadline = clock.monotonic() + float(self.values["wait_for_subscribers_s"])
        # a recorder derives /robot_description and the frames itself: no subscriber of them
        # is waited for (the wait would last its whole length, 20 s in a test)
        # (stored under the recorder's namespace or at the root: known by their last name)
        view = {spec.name.lstrip("/") for spec in contract.VIEW_TOPICS}
        awaited = [p for topic, p in self.pubs.items() if topic.rsplit("/", 1)[-1] not in view]
        while clock.monotonic() < deadline and self._running and not all(
                p.get_subscription_count() > 0 for p in awaited):
            clock.sleep(0.05)
        clock.sleep(float(self.values["delay_s"]))
        try:
            while self._running:
                first = None
                start = clock.monotonic()
                for ts, topic, data in self.bag.timeline(self.topics):
                    if first is None:
                        first = ts + offset
                    if ts < first:
                        continue
                    clock.sleep(start + (ts - first) * 1e-9 / rate - clock.monotonic())
                    if not self._running:
                        return
                    self.pubs[topic].publish(data)
                    self.published += 1
                    if self.clock_pub is not None:
                        msg = Clock()
                        msg.clock.sec, msg.clock.nanosec = from_ns(ts)
                        self.clock_pub.publish(msg)
                if not self.values["loop"]:
                    break
        except BagError as exc:
            self.get_logger().error(str(exc))
        except Exception as exc:  # publishing after shutdown
            if self.context.ok():
                self.get_logger().error(f"replay stopped: {exc!r}")
        self.get_logger().info(f"replayed {self.published} messages from {self.bag.path}")
        self.done.set()
        if self.values["exit_at_end"]:
            clock.sleep(0.5)  # reliable delivery of the last messages
            rclpy.try_shutdown(context=self.context)

    def destroy_node(self) -> None:
        """Stop the replay thread, then destroy the node."""
        self._running = False
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the replay node; the exit status."""
    return run_node(ReplayNode, args, usage=parameter_usage("replay", __doc__, PARAMETERS))


if __name__ == "__main__":
    raise SystemExit(main())


def _loadable(msgtype: str) -> bool:
    """Whether this Python has the message class of ``msgtype`` (``tf2_msgs/msg/TFMessage``
    is not among common_interfaces, which is all a venv has)."""
    try:
        message_class(msgtype)
    except (ImportError, AttributeError):
        return False
    return True
