"""One bag per move: the trigger window plus margins, from a stream of messages."""

from __future__ import annotations

import pytest

from flm_analysis.move_splitter import MoveSplitter

MS = 1_000_000
TRIGGER = 9


class Sink:
    def __init__(self) -> None:
        self.items: list[tuple[int, int, bytes]] = []
        self.closed = False

    def write_many(self, messages: list[tuple[int, int, bytes]]) -> None:
        assert not self.closed
        self.items += messages

    def close(self) -> None:
        self.closed = True


def run(edges_ms: list[tuple[int, bool]], end_ms: int, before_ms: int = 100,
        after_ms: int = 300) -> list[Sink]:
    sinks: list[Sink] = []

    def open_bag(k: int) -> Sink:
        assert k == len(sinks) + 1
        sinks.append(Sink())
        return sinks[-1]

    splitter = MoveSplitter(open_bag, before_ms * MS, after_ms * MS, TRIGGER,
                            lambda data: data == b"rising")
    edges = dict(edges_ms)
    for t in range(end_ms):
        splitter.add(t * MS, 0, b"laser")
        if t in edges:
            splitter.add(t * MS, TRIGGER, b"rising" if edges[t] else b"falling")
    splitter.close()
    return sinks


def span_ms(sink: Sink) -> tuple[int, int]:
    return sink.items[0][0] // MS, sink.items[-1][0] // MS


@pytest.mark.parametrize(("before", "after"), [(100, 300), (0, 0), (500, 50)])
def test_each_move_gets_its_window_and_margins(before: int, after: int) -> None:
    sinks = run([(1000, True), (2000, False), (4000, True), (5000, False)], 7000, before,
                after)
    assert len(sinks) == 2 and all(s.closed for s in sinks)
    assert span_ms(sinks[0]) == (1000 - before, 2000 + after)
    assert span_ms(sinks[1]) == (4000 - before, 5000 + after)
    assert sum(1 for i in sinks[0].items if i[1] == TRIGGER) == 2


def test_a_move_inside_the_last_ones_margin_gets_its_own_bag_and_cuts_that_margin() -> None:
    # repeats: each trial its own bag, even when one begins before the last one's margin ends
    sinks = run([(1000, True), (2000, False), (2100, True), (3000, False)], 5000)
    assert len(sinks) == 2 and all(s.closed for s in sinks)
    assert span_ms(sinks[0]) == (900, 2100)  # cut where the next move rose
    assert span_ms(sinks[1]) == (2000, 3300)  # its own margin before: the bags overlap
    assert [i[2] for i in sinks[1].items if i[1] == TRIGGER] == [b"rising", b"falling"]


def test_a_recording_that_ends_during_a_move_closes_its_bag() -> None:
    sinks = run([(1000, True)], 1500)
    assert len(sinks) == 1 and sinks[0].closed and span_ms(sinks[0]) == (900, 1499)


def test_no_trigger_no_bag() -> None:
    assert run([], 3000) == []
