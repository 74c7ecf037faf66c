"""Making a bag whose recorder could not finish it (SIGKILL, a power cut, a full disk) whole
again, as ``ros2 bag reindex`` does for rosbag2: afterwards rosbags, rosbag2, the ``mcap``
tools, Foxglove and PlotJuggler open it (they need the MCAP summary and metadata.yaml).

- MCAP: every whole record is kept, the half-written one at the end is cut off (which also
  frees the space a full disk needs for the summary), and the writer's own close() writes the
  summary, the footer and metadata.yaml (flm_common.bag.mcap_writer.McapBagWriter.resume).
- sqlite3: the database holds every message committed by the writer's last flush; metadata.yaml
  is made from its tables, with the custom_data of the metadata.yaml kept while recording.

Checked against rosbags' Reader and the ``mcap`` package's reader (tests/test_bag_repair.py).
No rclpy."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import yaml

from flm_common.bag.mcap_records import MAGIC
from flm_common.bag.mcap_writer import McapBagWriter, _yaml, bagfile_information
from flm_common.errors import BagError

__all__ = ["RESERVE_FILE", "is_whole", "reindex", "sqlite_metadata", "write_metadata"]

#: the space a recorder keeps in its bag's folder for the summary (flm_analysis.recording);
#: a killed recorder leaves it, and reindex gives it back first
RESERVE_FILE = ".flm-reserve"


def is_whole(path: Path) -> bool:
    """A bag directory with its metadata.yaml and, for MCAP, a file that ends in a footer."""
    if not (path / "metadata.yaml").exists():
        return False
    for file in path.glob("*.mcap"):
        with file.open("rb") as f:
            if f.seek(0, 2) < 2 * len(MAGIC) + 29:
                return False
            f.seek(-len(MAGIC), 2)
            if f.read() != MAGIC:
                return False
    return True


def sqlite_metadata(db: Path, custom_data: dict[str, str] | None,
                    counts: dict[int, int] | None = None,
                    span: tuple[int, int] | None = None) -> dict[str, Any]:
    """rosbag2's metadata (version 9) of a sqlite3 bag, from what its database holds;
    ``counts`` (by topic id) and ``span`` (first and last timestamp [ns]): the writer's own,
    which spare counting every message again."""
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        topics = con.execute("SELECT id, name, type, serialization_format, offered_qos_profiles,"
                             " type_description_hash FROM topics ORDER BY id").fetchall()
        if counts is None or span is None:
            counts = dict(con.execute(
                "SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id"))
            span = con.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
        first, last = span
    except sqlite3.DatabaseError as exc:
        raise BagError(f"{db}: not a readable rosbag2 database: {exc}") from exc
    finally:
        con.close()
    total = sum(counts.values())
    start = int(first) if total else 0
    duration = int(last) - start if total else 0
    return bagfile_information("sqlite3", db.name, start, duration, [
        (name, msgtype, yaml.safe_load(qos) or [], digest, counts.get(tid, 0))
        for tid, name, msgtype, _, qos, digest in topics], custom_data)


def write_metadata(path: Path, info: dict[str, Any]) -> None:
    """metadata.yaml, replaced in one step: a reader never sees half of it."""
    tmp = path / "metadata.yaml.tmp"
    tmp.write_text(_yaml(info))
    tmp.replace(path / "metadata.yaml")


def _metadata(path: Path) -> Any:
    try:
        return yaml.safe_load((path / "metadata.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return None


def _custom_data(path: Path) -> dict[str, str]:
    try:
        return dict(_metadata(path)["rosbag2_bagfile_information"].get("custom_data") or {})
    except (KeyError, TypeError, AttributeError):
        return {}


def reindex(path: str | Path, force: bool = False) -> dict[str, Any]:
    """Make the bag at ``path`` whole (a bag already whole is left as it is unless ``force``).
    The result: what was found and done, as plain data. BagError: it cannot be done (not a
    bag, no space even after the cut, ...)."""
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"{path}: no such bag directory")
    mcaps = sorted(path.glob("*.mcap"))
    dbs = sorted(path.glob("*.db3"))
    result: dict[str, Any] = {"bag": str(path), "storage": "mcap" if mcaps else "sqlite3"}
    (path / RESERVE_FILE).unlink(missing_ok=True)
    try:
        if mcaps:
            if is_whole(path) and not force:
                return {**result, "action": "whole", "cut_bytes": 0, "corrupt_chunks": 0}
            writer, found = McapBagWriter.resume(path)
            writer.close()
            info = writer.info()["rosbag2_bagfile_information"]
            result.update(cut_bytes=found.cut_bytes, corrupt_chunks=found.corrupt_chunks,
                          action="rewritten" if found.was_whole else "repaired")
        elif len(dbs) == 1:
            # the database is the record: metadata.yaml (kept while recording) is checked
            # against it, and made again when it differs
            full = sqlite_metadata(dbs[0], _custom_data(path))
            info = full["rosbag2_bagfile_information"]
            same = _metadata(path) == yaml.safe_load(_yaml(full))
            if not same or force:
                write_metadata(path, full)
            result.update(cut_bytes=0, corrupt_chunks=0,
                          action="whole" if same and not force else "repaired")
        else:
            raise BagError(f"{path}: not a rosbag2 bag (no .mcap file, {len(dbs)} .db3 files)")
    except ValueError as exc:
        raise BagError(str(exc)) from exc
    except OSError as exc:
        raise BagError(f"{path}: {exc} (free some space and run it again: nothing whole "
                       "is lost)") from exc
    result["messages"] = info["message_count"]
    result["topics"] = {t["topic_metadata"]["name"]: t["message_count"]
                        for t in info["topics_with_message_count"]}
    result["custom_data"] = sorted(info.get("custom_data") or {})
    return result
