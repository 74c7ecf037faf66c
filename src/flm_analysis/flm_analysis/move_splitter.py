"""One bag per move, while recording: each trigger window (rising edge to falling edge) plus
margins before and after goes to a bag of its own, also when the next move begins inside the
last one's margin (that margin is then cut short, and the two bags overlap). Pure: the
recorder hands it messages and a way to open bags."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Protocol

__all__ = ["BagSink", "MoveSplitter"]


class BagSink(Protocol):
    """Where one move's messages go: a bag writer."""

    def write_many(self, messages: list[tuple[int, int, bytes]]) -> None:
        """Write (stamp, topic index, bytes) messages."""

    def close(self) -> None:
        """Finish the bag."""


class MoveSplitter:
    """One bag per move: the messages from ``before`` ahead of each trigger's rising edge to
    ``after`` past its falling edge."""

    def __init__(self, open_bag: Callable[[int], BagSink], before_ns: int, after_ns: int,
                 trigger_index: int, edge_of: Callable[[bytes], bool]) -> None:
        """``open_bag(k)``: a new bag for move k (from 1); ``edge_of(data)``: True for a rising
        trigger message, False for a falling one."""
        self.open_bag = open_bag
        self.before_ns = before_ns
        self.after_ns = after_ns
        self.trigger_index = trigger_index
        self.edge_of = edge_of
        self._recent: deque[tuple[int, int, bytes]] = deque()
        self._active: BagSink | None = None
        self._close_at: int | None = None
        self.moves = 0
        self.cut_margins = 0  # moves whose margin after was cut by the next move

    @property
    def active(self) -> BagSink | None:
        """The bag of the move being written, if one is."""
        return self._active

    def add(self, ts: int, index: int, data: bytes) -> None:
        """Take one message (stamp [ns], topic index, bytes) of the recording, in time order."""
        item = (ts, index, data)
        if self._active is not None and self._close_at is not None and ts > self._close_at:
            self._finish()
        if index == self.trigger_index:
            rising = self.edge_of(data)
            if rising:
                # a move that begins inside the last one's margin (repeats, or an edge that
                # arrived late) gets a bag of its own too: the last one's margin ends here,
                # and the new bag starts with its own margin before (the bags overlap)
                if self._active is not None:
                    self.cut_margins += 1
                    self._finish()
                self.moves += 1
                self._active = self.open_bag(self.moves)
                # the margin's laser and hub data; the edges in it are the last move's
                self._active.write_many([m for m in self._recent
                                         if m[1] != self.trigger_index])
            elif self._active is not None:
                self._close_at = ts + self.after_ns
        if self._active is not None:
            self._active.write_many([item])
        # the last before_ns of messages, whatever bag they went to: the next move's margin
        self._recent.append(item)
        while self._recent and self._recent[0][0] < ts - self.before_ns:
            self._recent.popleft()

    def _finish(self) -> None:
        if self._active is not None:
            self._active.close()
        self._active = None
        self._close_at = None

    def close(self) -> None:
        """Finish the move's bag that is open, if any."""
        self._finish()
