"""flm reindex: a bag its recorder could not finish (SIGKILL, a full disk)
made whole, so that other people's readers open it. The outside references: rosbags' Reader
(rosbag2's format in Python: it needs metadata.yaml and, for MCAP, the summary and footer) and
the ``mcap`` package's reader (the MCAP project's own), both through tests/bag_readers.py; the
expected messages are what the writer had flushed before the cut, not what flm's reader finds."""

from __future__ import annotations

import errno
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from flm_common import contract
from flm_common.bag import mcap_writer as mcap_bag
from flm_common.bag.repair import RESERVE_FILE, reindex
from flm_common.bag.topics import mcap_topic
from flm_common.bag.writer import BagWriter
from flm_common.errors import BagError

sys.path.insert(0, os.path.dirname(__file__))
from bag_readers import read_by_others
from synthetic_bags import EPOCH_NS, range_msg

TOPICS = [(contract.TOPIC_LASER_TIP, "/flm/laser/tip"),
          (contract.TOPIC_LASER_MID, "/flm/laser/mid")]


def _killed_mcap(path: Path, flushes: int = 6, per_flush: int = 50) -> list[tuple[int, int]]:
    """A bag whose writer flushed ``flushes`` times and was then killed (its file closed as it
    is): the file size and the messages on the disk after each flush."""
    writer = mcap_bag.McapBagWriter(path, [mcap_topic(s, n) for s, n in TOPICS],
                                    custom_data={"run.notes": "cut"})
    marks = []
    for k in range(flushes * per_flush):
        writer.write_many([(EPOCH_NS + k * 1_000_000, k % 2,
                            range_msg(EPOCH_NS + k * 1_000_000, "laser_tip", 0.1))])
        if k % per_flush == per_flush - 1:
            writer.flush()
            marks.append((writer._io.tell(), sum(writer.counts)))
    writer.abort()
    return marks


def _cut(bag: Path, size: int) -> None:
    file = next(bag.glob("*.mcap"))
    file.write_bytes(file.read_bytes()[:size])


@pytest.mark.parametrize("where", ["at a flush", "in a message index", "in a chunk",
                                   "in the first chunk's index"])
@pytest.mark.fault_drill
def test_a_cut_mcap_bag_is_made_whole_with_every_flushed_message(tmp_path, monkeypatch, where):
    monkeypatch.setattr(mcap_bag, "CHUNK_BYTES", 2_000)
    bag = tmp_path / "bag"
    marks = _killed_mcap(bag)
    size, expected = {"at a flush": (marks[-1][0], 300),
                      "in a message index": (marks[-1][0] - 10, 300),
                      "in a chunk": (marks[2][0] + 200, 150),
                      "in the first chunk's index": (marks[0][0] - 1, 50)}[where]
    _cut(bag, size)
    with pytest.raises(Exception):  # noqa: B017 - rosbags' own error: no metadata.yaml
        Reader(bag).open()
    done = reindex(bag)
    assert done["action"] == "repaired" and done["messages"] == expected
    counts = read_by_others(bag)
    assert counts == {"/flm/laser/tip": expected // 2, "/flm/laser/mid": expected // 2}
    with Reader(bag) as reader:
        assert reader.storage.metadata.custom == {"run.notes": "cut"}
        stamps = [ts for _, ts, _ in reader.messages()]
    assert stamps == [EPOCH_NS + k * 1_000_000 for k in range(expected)]
    assert reindex(bag)["action"] == "whole"  # twice: nothing more to do


@pytest.mark.fault_drill
def test_a_damaged_chunk_is_left_out_and_the_rest_kept(tmp_path):
    bag = tmp_path / "bag"
    marks = _killed_mcap(bag)
    file = next(bag.glob("*.mcap"))
    data = bytearray(file.read_bytes())
    data[marks[1][0] + 300] ^= 0xFF  # inside the third flush's chunk (one chunk a flush)
    file.write_bytes(bytes(data))
    done = reindex(bag)
    assert done["corrupt_chunks"] == 1 and done["messages"] == 250
    assert sum(read_by_others(bag).values()) == 250


def test_a_whole_bag_rewritten_is_the_same_bytes(tmp_path):
    bag = tmp_path / "bag"
    with mcap_bag.McapBagWriter(bag, [mcap_topic(s, n) for s, n in TOPICS],
                                custom_data={"a": "1"}) as writer:
        writer.write_many((EPOCH_NS + k * 1000, k % 2,
                           range_msg(EPOCH_NS + k * 1000, "laser_tip", 0.2))
                          for k in range(100))
    copy = tmp_path / "copy"
    shutil.copytree(bag, copy)
    assert reindex(copy)["action"] == "whole"
    assert reindex(copy, force=True)["action"] == "rewritten"
    for name in ("bag.mcap", "metadata.yaml"):
        assert (copy / name).read_bytes() == (bag / name).read_bytes(), name


def test_a_killed_sqlite3_bag_keeps_what_was_flushed(tmp_path):
    bag = tmp_path / "db"
    writer = BagWriter(bag, TOPICS, storage="sqlite3", custom_data={"run.notes": "db"})
    writer.write_many((EPOCH_NS + k * 1000, k % 2,
                       range_msg(EPOCH_NS + k * 1000, "laser_tip", 0.2))
                      for k in range(100))
    writer.flush()
    # flushed: rosbags opens it as it is, counts matching the database
    assert read_by_others(bag) == {"/flm/laser/tip": 50, "/flm/laser/mid": 50}
    writer.write_many((EPOCH_NS + k * 1000, 0,
                       range_msg(EPOCH_NS + k * 1000, "laser_tip", 0.2))
                      for k in range(100, 140))
    writer.abort()  # killed: the 40 not flushed are not in the database
    # the metadata.yaml kept while recording is the database's: nothing to repair
    assert reindex(bag)["action"] == "whole"
    with Reader(bag) as reader:
        assert reader.storage.metadata.custom == {"run.notes": "db"}
        assert reader.message_count == 100
    (bag / "metadata.yaml").unlink()  # lost too: made again from the database
    done = reindex(bag)
    assert done["action"] == "repaired" and done["messages"] == 100
    assert read_by_others(bag) == {"/flm/laser/tip": 50, "/flm/laser/mid": 50}


@pytest.mark.parametrize("content", [b"", b"not a bag", b"\x89MCAP0\r\n"])
def test_what_is_not_a_bag_gets_one_line(tmp_path, content):
    bag = tmp_path / "bad"
    bag.mkdir()
    (bag / "bad.mcap").write_bytes(content)
    with pytest.raises(BagError, match="bad"):
        reindex(bag)
    with pytest.raises(BagError, match="no such bag"):
        reindex(tmp_path / "missing")


def test_flm_reindex_on_the_command_line(tmp_path, monkeypatch):
    monkeypatch.setattr(mcap_bag, "CHUNK_BYTES", 2_000)
    bag = tmp_path / "bag"
    marks = _killed_mcap(bag)
    _cut(bag, marks[-1][0] - 10)
    (bag / RESERVE_FILE).write_bytes(bytes(10))  # what a killed recorder leaves
    run = subprocess.run([shutil.which("flm"), "reindex", str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "repaired (mcap): 300 messages on 2 topics" in run.stdout
    assert not (bag / RESERVE_FILE).exists()
    bad = subprocess.run([shutil.which("flm"), "reindex", str(tmp_path / "nothing")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


# -- the recorder, across processes: SIGKILL, and a full filesystem ---------------------------
def _small_tmpfs(path: Path, size: str):
    """A tmpfs of ``size`` at ``path``: a disk that really fills up (ENOSPC from the kernel)."""
    path.mkdir()
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                           capture_output=True, text=True)
    if mount.returncode != 0:
        pytest.skip(f"a tmpfs cannot be mounted here (needs root): {mount.stderr.strip()}")
    return path


@pytest.fixture
def full_disk(tmp_path):
    disk = _small_tmpfs(tmp_path / "disk", "3m")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def _errno_of_full(disk: Path) -> int:
    try:
        (disk / "probe").write_bytes(bytes(8 << 20))
    except OSError as exc:
        return exc.errno or 0
    finally:
        (disk / "probe").unlink(missing_ok=True)
    return 0


@pytest.mark.slow
@pytest.mark.fault_drill
def test_a_recorder_that_fills_the_disk_leaves_a_whole_bag(ros_env, full_disk):
    """The twin recorded onto a 3 MiB tmpfs until it is full: the recorder ends itself with
    status 1 and one line; the bag it leaves opens in rosbags and mcap as it is."""
    from test_recorder import finish, start

    assert _errno_of_full(full_disk) == errno.ENOSPC
    bag = full_disk / "bag"
    recorder = start(ros_env, "recorder", bag=bag, nodes="['']")
    twin = start(ros_env, "twin", wait_for_subscribers_s=60.0)
    try:
        code, err = finish(recorder, None, timeout=240)
    finally:
        finish(twin, signal.SIGINT)
    assert code == 1, err
    assert "No space left on device" in err, err
    said = re.search(r"the bag is closed with the (\d+) messages on the disk", err)
    assert said, err
    counts = read_by_others(bag)  # as it is: no flm reindex needed
    assert sum(counts.values()) == int(said.group(1)) and counts["/laser/tip"] > 1000
    assert not (bag / RESERVE_FILE).exists()
