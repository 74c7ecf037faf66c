"""The recorder's storage, without ROS: one bag (flm_common.bag.writer, MCAP or sqlite3), the
optional bag per move (flm_analysis.move_splitter), the counts per topic, and the latch that
stops everything at the first write error, keeping what was written. The recorder node
(flm_analysis.recorder_node) hands it each message's bytes with its arrival time."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from flm_analysis.errors import RecordingError
from flm_analysis.move_splitter import MoveSplitter
from flm_common import contract
from flm_common.bag.repair import RESERVE_FILE, reindex
from flm_common.bag.writer import BagWriter
from flm_common.contract import TopicSpec
from flm_common.errors import BagError
from flm_common.health import ERROR, OK, Status

__all__ = ["RESERVE_BYTES", "Recording"]

#: kept free in the bag's folder while recording: the summary of some 14,000 chunks (two hours
#: at the recorder's default flush_s) and metadata.yaml fit when the disk is full
RESERVE_BYTES = 1 << 20


class Recording:
    """A bag being recorded, without ROS: raw messages kept in order, the latched ones remembered, a
    write error latched with what was written, optionally one bag per move."""

    def __init__(self, path: Path, stored: Sequence[tuple[TopicSpec, str]], storage: str,
                 config: Mapping[str, str], say: Callable[[str], None],
                 per_move: tuple[int, int] | None = None,
                 edge_of: Callable[[bytes], bool] | None = None) -> None:
        """``stored``: each recorded topic's spec and the (fully qualified) name it is stored
        under, in subscription order (a message's index); ``per_move``: (before, after) margins
        [ns] of one bag per move, ``edge_of(data)`` telling a rising trigger message from a
        falling one; ``say``: a line for the log. RecordingError: the bag cannot be made."""
        self.path = path
        self.config = dict(config)
        self.stored = list(stored)
        self.say = say
        self.failed: str | None = None
        self.counts = dict.fromkeys((spec.name for spec, _ in self.stored), 0)
        self._names = [spec.name for spec, _ in self.stored]
        # the latest message of each latched view topic (the description, the fixed frames),
        # by index: every move bag starts with them, so that it too opens with the robot drawn
        self._view_latched = {i for i, (spec, _) in enumerate(self.stored)
                              if spec in contract.VIEW_TOPICS and spec.qos.transient_local}
        self._latched: dict[int, tuple[int, bytes]] = {}
        if path.exists():
            raise RecordingError(f"{path} exists: a recorder never overwrites a bag")
        self.splitter: MoveSplitter | None = None
        if per_move is not None:
            self.splitter = self._splitter(storage, config, per_move, edge_of)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.writer: BagWriter | None = BagWriter(path, self.stored, storage, dict(config))
            # room for the summary and metadata.yaml, given back when the disk fills up
            (path / RESERVE_FILE).write_bytes(bytes(RESERVE_BYTES))
        except OSError as exc:
            raise RecordingError(f"cannot create {path}: {exc}") from exc

    def _splitter(self, storage: str, config: Mapping[str, str], margins: tuple[int, int],
                  edge_of: Callable[[bytes], bool] | None) -> MoveSplitter:
        if storage != "mcap":
            raise RecordingError("per_move writes MCAP bags: set storage:=mcap")
        if contract.TOPIC_TRIGGER.name not in self._names or edge_of is None:
            raise RecordingError("per_move needs the trigger topic among topics")

        def open_move(k: int) -> BagWriter:
            path = self.path.parent / f"{self.path.name}_move{k:03d}"
            self.say(f"move {k}: {path}")
            # the run's configuration as known now: the nodes' parameters came after the start
            writer = BagWriter(path, self.stored, custom_data={**self.config, "move": str(k)})
            writer.write_many([(ts, index, data)
                               for index, (ts, data) in sorted(self._latched.items())])
            return writer

        return MoveSplitter(open_move, margins[0], margins[1],
                            self._names.index(contract.TOPIC_TRIGGER.name), edge_of)

    @property
    def messages(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())

    def keep(self, ts: int, index: int, data: bytes) -> bool:
        """Store one message (arrival time [ns], subscription index, bytes); False once the
        recording has failed (this message, or one before it)."""
        writer = self.writer
        if self.failed or writer is None:
            return self.failed is None
        try:
            writer.write_many([(ts, index, data)])
            self.counts[self._names[index]] += 1
            if index in self._view_latched:
                self._latched[index] = (ts, data)
            if self.splitter is not None:
                cut = self.splitter.cut_margins
                self.splitter.add(ts, index, data)
                if self.splitter.cut_margins != cut:
                    self.say(f"move {self.splitter.moves} began inside the last move's margin "
                             "after: that move's bag ends there")
        except OSError as exc:
            self._fail(exc)
            return False
        return True

    def add_config(self, values: Mapping[str, str]) -> bool:
        """More of the run's configuration (a node's parameters, once it is up)."""
        if self.writer is None:
            return self.failed is None
        self.config.update(values)
        try:
            self.writer.add_custom_data(dict(values))
            active = self.splitter.active if self.splitter is not None else None
            if isinstance(active, BagWriter):
                active.add_custom_data(dict(values))
        except OSError as exc:
            self._fail(exc)
            return False
        return True

    def flush(self) -> bool:
        """Write what is buffered; False once a write has failed."""
        if self.failed or self.writer is None:
            return self.failed is None
        try:
            self.writer.flush()
            # the move being recorded too: a killed recorder leaves its bag readable as well
            active = self.splitter.active if self.splitter is not None else None
            if isinstance(active, BagWriter):
                active.flush()
        except OSError as exc:
            self._fail(exc)
            return False
        return True

    def _fail(self, exc: OSError) -> None:
        writer, self.writer = self.writer, None
        self._close_splitter()
        if writer is not None:
            writer.abort()
        self._release_reserve()
        self.failed = (f"writing {self.path} failed ({exc}); the recorder stops: "
                       f"{self._made_whole()}")

    def _made_whole(self) -> str:
        """The bag left by a failed write made whole (flm reindex) and what it keeps."""
        kept, why = _make_whole(self.path)
        if kept is None:
            return f"{self.messages} messages were stored; what reached the disk is kept, {why}"
        return (f"the bag is closed with the {kept} messages on the disk "
                f"({self.messages} were stored)")

    def _release_reserve(self) -> None:
        (self.path / RESERVE_FILE).unlink(missing_ok=True)

    def _made_whole_move(self) -> str:
        """The move's bag a failed close left, made whole as the recording's is."""
        active = self.splitter.active if self.splitter is not None else None
        if not isinstance(active, BagWriter):
            return "nothing to make whole"
        active.abort()
        kept, why = _make_whole(active.path)
        if kept is None:
            return why.removeprefix("and ")
        return f"{active.path} closed with the {kept} messages on the disk"

    def _close_splitter(self) -> None:
        if self.splitter is not None:
            try:
                self.splitter.close()
            except OSError as exc:
                self.say(f"closing the last move's bag: {exc}; {self._made_whole_move()}")
            self.splitter = None

    def close(self) -> None:
        """Close the per-move bag and the bag (safe twice); a failing disk is said, not
        raised: the bag is made whole from what reached the disk."""
        writer = self.writer
        if writer is None:
            return
        self.writer = None
        self._close_splitter()
        self._release_reserve()
        try:
            writer.close()
        except OSError as exc:
            writer.abort()
            self.say(f"closing {self.path}: {exc}; {self._made_whole()}")
            return
        self.say(f"closed {self.path}: {self.messages} messages")

    def status(self) -> Status:
        """What is in the bag so far, per topic under its stored name: how a user (or a test)
        sees that the recorder has everything before stopping it."""
        values: dict[str, object] = {
            "messages": self.messages,
            **{stored: self.counts[spec.name] for spec, stored in self.stored}}
        if self.failed:
            return Status(ERROR, self.failed, values)
        return Status(OK, f"recording to {self.path}", values)


def _make_whole(path: Path) -> tuple[int | None, str]:
    """flm reindex of a bag a failed write left: the messages it keeps, or None and why not."""
    try:
        return int(reindex(path, force=True)["messages"]), ""
    except BagError as exc:
        return None, f"and `flm reindex {path}` makes it whole once there is space ({exc})"
