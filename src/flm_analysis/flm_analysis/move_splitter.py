"""One bag per move, while recording: each trigger window (rising edge to falling edge) plus
margins before and after goes to a bag of its own. Pure: the recorder hands it messages and a
way to open bags."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Protocol

__all__ = ["BagSink", "MoveSplitter"]


class BagSink(Protocol):
    def write_many(self, messages: list[tuple[int, int, bytes]]) -> None: ...

    def close(self) -> None: ...


class MoveSplitter:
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

    @property
    def active(self) -> BagSink | None:
        """The bag of the move being written, if one is."""
        return self._active

    def add(self, ts: int, index: int, data: bytes) -> None:
        item = (ts, index, data)
        if self._active is not None and self._close_at is not None and ts > self._close_at:
            self._finish()
        if index == self.trigger_index:
            rising = self.edge_of(data)
            if rising and self._active is None:
                self.moves += 1
                self._active = self.open_bag(self.moves)
                self._active.write_many(list(self._recent))
                self._recent.clear()
                self._close_at = None
            elif rising:
                self._close_at = None  # the next move began inside this one's margin
            elif self._active is not None:
                self._close_at = ts + self.after_ns
        if self._active is not None:
            self._active.write_many([item])
        else:
            self._recent.append(item)
            while self._recent and self._recent[0][0] < ts - self.before_ns:
                self._recent.popleft()

    def _finish(self) -> None:
        if self._active is not None:
            self._active.close()
        self._active = None
        self._close_at = None

    def close(self) -> None:
        self._finish()
