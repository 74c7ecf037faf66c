"""The recorder's storage without DDS (flm_analysis.recording): messages counted and stored
under their fully qualified names, a bag per move from the trigger's edges, an existing bag
never overwritten, per_move refused on sqlite3, and a write error latched with what was written
kept. Bags are read back with rosbags' own Reader (the other side, not flm's reader)."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from flm_analysis.errors import RecordingError
from flm_analysis.recording import Recording
from flm_common import contract
from flm_common.health import ERROR, OK

STORED = [(contract.TOPIC_LASER_TIP, "/flm/laser/tip"), (contract.TOPIC_TRIGGER, "/flm/trigger")]
MS = 1_000_000


def counts_by_rosbags(path: Path) -> dict[str, int]:
    with Reader(path) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_messages_are_counted_and_stored_under_their_qualified_names(tmp_path, storage):
    said: list[str] = []
    rec = Recording(tmp_path / "bag", STORED, storage, {"run.notes": "x"}, said.append)
    for k in range(30):
        assert rec.keep(k * MS, 0, bytes(24))
    assert rec.status().level == OK and rec.status().values["/flm/laser/tip"] == 30
    rec.close()
    rec.close()  # safe twice
    assert counts_by_rosbags(tmp_path / "bag") == {"/flm/laser/tip": 30, "/flm/trigger": 0}
    assert said == [f"closed {tmp_path / 'bag'}: 30 messages"]


def test_a_bag_per_move_holds_the_trigger_window_and_its_margins(tmp_path):
    rec = Recording(tmp_path / "bag", STORED, "mcap", {}, lambda text: None,
                    per_move=(10 * MS, 20 * MS), edge_of=lambda data: data == b"rise")
    for k in range(200):
        rec.keep(k * MS, 0, bytes(24))
        if k in (50, 100):
            rec.keep(k * MS, 1, b"rise" if k == 50 else b"fall")
    rec.close()
    moves = counts_by_rosbags(tmp_path / "bag_move001")
    # 10 ms before the rise .. 20 ms after the fall, both edges
    assert moves == {"/flm/laser/tip": 11 + 50 + 20, "/flm/trigger": 2}
    assert not (tmp_path / "bag_move002").exists()


def test_what_cannot_be_recorded_is_refused_before_a_bag_is_made(tmp_path):
    (tmp_path / "old").mkdir()
    with pytest.raises(RecordingError, match="never overwrites"):
        Recording(tmp_path / "old", STORED, "mcap", {}, print)
    with pytest.raises(RecordingError, match="storage:=mcap"):
        Recording(tmp_path / "new", STORED, "sqlite3", {}, print, per_move=(0, 0),
                  edge_of=bool)
    with pytest.raises(RecordingError, match="trigger topic"):
        Recording(tmp_path / "new", STORED[:1], "mcap", {}, print, per_move=(0, 0),
                  edge_of=bool)
    assert not (tmp_path / "new").exists()


def test_a_write_error_is_latched_and_what_was_written_is_kept(tmp_path):
    rec = Recording(tmp_path / "bag", STORED, "mcap", {}, lambda text: None)
    for k in range(10):
        rec.keep(k * MS, 0, bytes(24))
    assert rec.flush()
    writer = rec.writer
    assert writer is not None

    def full(*args: object) -> None:
        raise OSError(28, "No space left on device")

    writer.write_many = full  # type: ignore[method-assign]
    assert not rec.keep(10 * MS, 0, bytes(24))
    assert not rec.keep(11 * MS, 0, bytes(24))  # latched: nothing more is tried
    status = rec.status()
    assert status.level == ERROR and "No space left" in status.message
    assert rec.counts["laser/tip"] == 10
    assert counts_by_rosbags(tmp_path / "bag")["/flm/laser/tip"] == 10


def test_a_move_bag_the_disk_fails_to_close_is_made_whole_from_its_last_flush(tmp_path):
    """A full disk as the move's bag closes (its summary cannot be written): the bag is made
    whole from what the flushes put on the disk, and rosbags opens it."""
    import errno

    said: list[str] = []
    rec = Recording(tmp_path / "bag", STORED, "mcap", {}, said.append,
                    per_move=(10 * MS, 20 * MS), edge_of=lambda data: data == b"rise")
    for k in range(200):
        rec.keep(k * MS, 0, bytes(24))
        if k == 50:
            rec.keep(k * MS, 1, b"rise")
        if k == 80:
            assert rec.flush()  # the recorder's flush_s timer: both bags to the disk

    def full(data: bytes) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    rec.splitter.active._mcap._io.write = full  # the move's bag cannot be finished
    rec.close()
    moves = counts_by_rosbags(tmp_path / "bag_move001")
    assert moves == {"/flm/laser/tip": 11 + 30, "/flm/trigger": 1}  # 40 .. 80 ms, the rise
    assert any("bag_move001 closed with the 42 messages on the disk" in line for line in said)
    assert counts_by_rosbags(tmp_path / "bag") == {"/flm/laser/tip": 200, "/flm/trigger": 1}


def test_every_move_bag_starts_with_the_description_and_the_fixed_frames(tmp_path):
    """The recorder writes the robot description and the fixed frames once, at the start of
    the run; each move's bag begins with them too (a viewer opens it with the robot drawn),
    and with nothing else from before its window (not the trigger, not hub/moving)."""
    from flm_common.bag.frames import description_cdr, static_frames_cdr

    stored = [*STORED, (contract.TOPIC_ROBOT_DESCRIPTION, "/flm/robot_description"),
              (contract.TOPIC_TF_STATIC, "/tf_static")]
    rec = Recording(tmp_path / "bag", stored, "mcap", {}, lambda text: None,
                    per_move=(10 * MS, 20 * MS), edge_of=lambda data: data == b"rise")
    rec.keep(0, 2, description_cdr())
    rec.keep(0, 3, static_frames_cdr(1))
    for k in range(1, 400):
        rec.keep(k * MS, 0, bytes(24))
        if k in (50, 100, 250, 300):
            rec.keep(k * MS, 1, b"rise" if k in (50, 250) else b"fall")
    rec.close()
    for move in ("bag_move001", "bag_move002"):
        assert counts_by_rosbags(tmp_path / move) == {
            "/flm/laser/tip": 11 + 50 + 20, "/flm/trigger": 2, "/flm/robot_description": 1,
            "/tf_static": 1}
        with Reader(tmp_path / move) as reader:
            conn = [c for c in reader.connections if c.topic == "/flm/robot_description"]
            assert [bytes(raw) for _, _, raw in reader.messages(connections=conn)] == [
                description_cdr()]
