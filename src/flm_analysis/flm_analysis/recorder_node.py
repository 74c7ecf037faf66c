"""`recorder`: the contract's topics to a rosbag2 bag, losing nothing at the rig's rates.

Subscriptions take the serialized bytes (no deserialization) with the contract's QoS (their own
history 10 s deep, flm_common.ros_qos.reader_qos: a recorder held up loses nothing), spun by an
EventsExecutor; each message is stamped with its arrival time, as `ros2 bag record` does.
Topics are stored under their subscriptions' resolved (fully qualified) names, as `ros2 bag
record` stores them (``/flm/laser/tip``). Both storages go through flm_common.bag.writer and
are synced to disk every ``flush_s`` (0.5 s), so a killed recorder loses at most that much:
MCAP writes its pending chunk (the run's configuration is at the start of the file as well as
in metadata.yaml), sqlite3 commits and rewrites metadata.yaml. ``flm reindex BAG`` makes a
killed recording whole (summary, metadata.yaml) for rosbags and rosbag2. Ctrl-C and SIGTERM
close the bag cleanly. A full disk (or any write error) ends the recorder with status 1 and one
line: the bag is closed with what reached the disk (1 MiB is kept free in its folder for that,
flm_analysis.recording.RESERVE_BYTES).
"""

from __future__ import annotations

import datetime
import json
import socket
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import TimeReference

from flm_analysis.errors import RecordingError
from flm_analysis.recording import Recording
from flm_common import contract
from flm_common.bag.frames import HubFrames, description_cdr, static_frames_cdr
from flm_common.cli_support import flm_version
from flm_common.diagnostics import OK, WARN, publish_status
from flm_common.health import Status
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import Param, ParameterError, check_values
from flm_common.realtime import THREAD_PRIORITY, ask_for_fifo
from flm_common.rig_setup import CUSTOM_DATA_KEY, load_setup
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import READER_HISTORY, message_class, qos_profile, reader_qos

__all__ = ["PARAMETERS", "RECORDED", "RECORD_HISTORY", "RecorderNode", "main"]

RECORDED = tuple(t for t in contract.TOPICS if t.name != contract.TOPIC_CLOCK.name)
#: unread messages each subscription keeps (flm_common.ros_qos.reader_qos)
RECORD_HISTORY = READER_HISTORY
PARAMETERS: tuple[Param, ...] = (
    Param("bag", "", "the bag folder to write (must not exist); empty: bags/flm_<UTC time>"),
    Param("storage", "mcap", "bag storage", choices=("mcap", "sqlite3")),
    Param("topics", [""], "topics to record; [''] = every contract topic but /clock"),
    Param("flush_s", 0.5, "write and sync the data to disk this often (a killed recorder loses "
          "at most this) [s]", 0.05, 10.0),
    Param("run.cable_pairs", -1, "cable pairs on the rig for this run (-1: not given)", -1, 2),
    Param("run.payload_kg", -1.0, "tip payload for this run [kg] (-1: not given)", -1.0, 10.0),
    Param("run.attachments_m", "", "cable attachment points along the link [m], e.g. 0.3,0.5"),
    Param("run.notes", "", "anything else about the run"),
    Param("setup", "", "the rig's set-up file (docs/setup.md: cable pairs, payload, ...), "
          "stored with every bag; empty: none"),
    Param("per_move", False, "also write one bag per move (BAG_move001, ...): the trigger's "
          "window plus margins (MCAP)"),
    Param("per_move.before_s", 1.0, "margin before a move's rising edge [s]", 0.0, 60.0),
    Param("per_move.after_s", 3.0, "margin after a move's falling edge [s]", 0.0, 600.0),
    Param("nodes", ["twin", "hub_driver", "daq"], "nodes whose parameters go into the bag "
          "(each once it is up)"),
    THREAD_PRIORITY,  # the thread that spins its subscriptions and writes
    Param("stop_grace_s", 3.0, "after Ctrl-C or SIGTERM, go on recording until no other node "
          "publishes a recorded topic (the sources' last messages come after the signal when "
          "a launcher stops every process at once), at most this long [s]; a second signal "
          "closes at once", 0.0, 60.0),
)
#: after the sources have gone, how long no new message must have come before the bag closes
#: (what was already on its way is still written) [s]
QUIET_S = 0.2


@dataclass
class _ParameterQuery:
    """One node's parameters being fetched: its two clients, then each request's future."""

    lister: Any  # rclpy Client of ListParameters
    getter: Any  # rclpy Client of GetParameters
    listed: Any = None  # the list request's Future, once sent
    got: Any = None  # the get request's Future, once sent


class RecorderNode(Node):
    """The ``recorder`` node: the contract's topics into a rosbag2 bag (raw, in one EventsExecutor),
    with the run's set-up and the other nodes' parameters."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        try:
            self.values = check_values(PARAMETERS, declare_parameters(self, PARAMETERS),
                                       "recorder")
            specs = self._topics()
            config = self._run_config()
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        # the thread that builds the node spins it (flm_common.node_main.run_node): it asks
        # for the real-time scheduling its callbacks then run with
        self.scheduling = ask_for_fifo(int(self.values["thread_priority"]))
        if self.scheduling.granted:
            self.get_logger().info(f"subscriptions: {self.scheduling.text()}")
        else:
            self.get_logger().warning(f"subscriptions: {self.scheduling.text()}")
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d_%H%M%S")
        self.path = Path(self.values["bag"] or f"bags/flm_{stamp}")
        # what each subscription resolves to (namespace and remaps applied): the bag's names;
        # then the description and the frames, written here (flm_common.bag.frames) as
        # robot_state_publisher would publish them, for a viewer's 3D panel on the bag
        stored = [(s, self.resolve_topic_name(s.name)) for s in (*specs, *contract.VIEW_TOPICS)]
        per_move = (round(1e9 * self.values["per_move.before_s"]),
                    round(1e9 * self.values["per_move.after_s"])) \
            if self.values["per_move"] else None
        self._stopping = False
        self.exit_code = 0
        self._specs = specs
        # the graceful stop: when the sources were seen gone, and the message count then
        self._sources_gone_at: float | None = None
        self._quiet_count = 0
        self._stop_said = False
        try:
            self.recording = Recording(self.path, stored, self.values["storage"],
                                       config, self._say, per_move, _rising_edge)
        except RecordingError as exc:
            raise StartupError(str(exc)) from exc
        view = {spec.name: len(specs) + i for i, spec in enumerate(contract.VIEW_TOPICS)}
        start = self.get_clock().now().nanoseconds
        self.recording.keep(start, view[contract.TOPIC_ROBOT_DESCRIPTION.name],
                            description_cdr())
        self.recording.keep(start, view[contract.TOPIC_TF_STATIC.name], static_frames_cdr(start))
        for index, spec in enumerate(specs):
            frames = view[contract.TOPIC_TF.name] \
                if spec.name == contract.TOPIC_JOINT_STATES.name else None
            self.create_subscription(message_class(spec.msg_type), spec.name,
                                     self._keeper(index, frames), reader_qos(spec), raw=True)
        self.create_timer(float(self.values["flush_s"]), self._flush)
        self.diagnostics = self.create_publisher(DiagnosticArray, contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))
        self.create_timer(1.0, self._publish_diagnostics)
        #: each node whose parameters go into the bag: None until it is up, then its query
        self._pending: dict[str, _ParameterQuery | None] = {
            n: None for n in self.values["nodes"] if n}
        self.create_timer(0.25, self._poll_nodes)
        self.get_logger().info(f"recording {len(specs)} topics to {self.path} "
                               f"({self.values['storage']})")

    def _topics(self) -> list[contract.TopicSpec]:
        wanted = [t for t in self.values["topics"] if t]
        if not wanted:
            return list(RECORDED)
        by_name = {t.name: t for t in RECORDED}
        unknown = [t for t in wanted if t not in by_name]
        if unknown:
            raise ParameterError(f"topics {unknown} are not in the contract; choose from "
                                 f"{sorted(by_name)}")
        return [by_name[t] for t in wanted]

    def _run_config(self) -> dict[str, str]:
        v = self.values
        config = {"flm_version": flm_version(), "host": socket.gethostname(),
                  "started_utc": datetime.datetime.now(datetime.UTC).isoformat(),
                  "namespace": self.get_namespace()}
        for key in ("run.cable_pairs", "run.payload_kg", "run.attachments_m", "run.notes"):
            if v[key] not in (-1, -1.0, ""):
                config[key] = str(v[key])
        if v["setup"]:
            setup = load_setup(v["setup"])  # SetupError: a ParameterError, one line
            for key, given in (("run.cable_pairs", setup.cable_pairs),
                               ("run.payload_kg", setup.payload_kg)):
                if key in config and float(config[key]) != given:
                    raise ParameterError(f"{key} {config[key]} contradicts the set-up file "
                                         f"{v['setup']} ({given}): give one of them")
            config[CUSTOM_DATA_KEY] = setup.to_yaml()
            config["setup_file"] = str(Path(v["setup"]).resolve())
        return config

    # -- the other nodes' parameters, once each is up (asynchronous: never block the spin) --
    def _poll_nodes(self) -> None:
        if self.recording.failed:
            return
        up = set(self.get_node_names())
        ns = self.get_namespace().rstrip("/")
        for name in list(self._pending):
            query = self._pending[name]
            if query is None:
                if name not in up:
                    continue
                query = self._pending[name] = _ParameterQuery(
                    self.create_client(ListParameters, f"{ns}/{name}/list_parameters"),
                    self.create_client(GetParameters, f"{ns}/{name}/get_parameters"))
            # a request sent before the client has matched the service is lost (DDS has no
            # reader for it yet) and its future never completes (ros2/rclcpp#1924): on a
            # loaded machine the twin's parameters were then missing from a bag (make test,
            # 2026-12-15). Send only to a ready service.
            if query.listed is None:
                if query.lister.service_is_ready():
                    query.listed = query.lister.call_async(ListParameters.Request())
            elif query.got is None:
                if query.listed.done() and query.getter.service_is_ready():
                    names = list(query.listed.result().result.names)
                    query.got = query.getter.call_async(GetParameters.Request(names=names))
            elif query.got.done():
                from rclpy.parameter import parameter_value_to_python

                names = query.listed.result().result.names
                values = {n: parameter_value_to_python(p)
                          for n, p in zip(names, query.got.result().values, strict=True)}
                self._store_config({f"node.{name}": json.dumps(values, sort_keys=True)})
                self.destroy_client(query.lister)
                self.destroy_client(query.getter)
                del self._pending[name]

    def _store_config(self, values: dict[str, str]) -> None:
        if not self.recording.add_config(values):
            self._stop()

    # -- writing -----------------------------------------------------------------------------
    def _keeper(self, index: int, frames: int | None = None) -> Any:
        """The callback storing subscription ``index``'s messages; with ``frames`` (the joint
        states), also the hub's frame derived from them under that index."""
        recording, clock = self.recording, self.get_clock()
        hub_frames = HubFrames()

        def keep(data: bytes) -> None:
            now = clock.now().nanoseconds
            if not recording.keep(now, index, data):
                self._stop()
            elif frames is not None and (frame := hub_frames.offer(now, data)):
                recording.keep(now, frames, frame)
        return keep

    def _publish_diagnostics(self) -> None:
        status = self.recording.status()
        level, message = status.level, status.message
        if not self.scheduling.granted and level == OK:
            level, message = WARN, f"{message}; real-time scheduling refused"
        publish_status(self, self.diagnostics, "bag", str(self.path),
                       Status(level, message,
                              {**status.values, "scheduling": self.scheduling.text()}))

    def _flush(self) -> None:
        if not self.recording.flush():
            self._stop()

    def _stop(self) -> None:
        """The recording failed (a full disk): say so once and end the recorder."""
        if self._stopping:
            return
        self._stopping = True
        self.exit_code = 1  # run_node's exit status: the recording failed
        self.get_logger().fatal(str(self.recording.failed))
        rclpy.try_shutdown(context=self.context)

    def _say(self, text: str) -> None:
        # after Ctrl-C the context is gone and with it /rosout
        if self.context.ok():
            self.get_logger().info(text)
        else:
            print(f"[recorder] {text}", file=sys.stderr)

    def ready_to_stop(self, elapsed_s: float) -> bool:
        """After a stop request (flm_common.node_main's graceful stop): true once no other
        node publishes a recorded topic and no message came for QUIET_S, or after
        ``stop_grace_s``."""
        if not self._stop_said:
            self._stop_said = True
            self._say(f"stop requested: recording until the sources have stopped (at most "
                      f"{float(self.values['stop_grace_s']):g} s; again to close at once)")
        if self._sources_gone_at is None:
            sources = [self.resolve_topic_name(s.name) for s in self._specs
                       if s.name != contract.TOPIC_DIAGNOSTICS.name]
            if elapsed_s >= float(self.values["stop_grace_s"]):
                self._say(f"closing: still published after {elapsed_s:.1f} s: "
                          f"{[t for t in sources if self.count_publishers(t)]}")
                return True
            if any(self.count_publishers(topic) for topic in sources):
                return False
            self._sources_gone_at = elapsed_s
            self._quiet_count = self.recording.messages
        if self.recording.messages != self._quiet_count:  # still arriving: wait on
            self._quiet_count = self.recording.messages
            self._sources_gone_at = elapsed_s
            return False
        return elapsed_s - self._sources_gone_at >= QUIET_S

    def close(self) -> None:
        """Close the bag (idempotent): its summary and metadata.yaml written."""
        recording = getattr(self, "recording", None)
        if recording is not None:
            recording.close()

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()


def _rising_edge(data: bytes) -> bool:
    return bool(deserialize_message(data, TimeReference).source == contract.TRIGGER_RISING)


def main(args: list[str] | None = None) -> int:
    """Run the recorder; the exit status."""
    code = run_node(RecorderNode, args, usage=parameter_usage("recorder", __doc__, PARAMETERS),
                    executor=EventsExecutor, graceful_stop=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
