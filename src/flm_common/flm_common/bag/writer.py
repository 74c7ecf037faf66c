"""The one way flm writes a rosbag2 bag of contract topics: MCAP through the bulk writer
(flm_common.bag.mcap_writer), sqlite3 through rosbags' Writer, behind one interface, with the topics
under their fully qualified names as ``ros2 bag record`` stores them (``/flm/laser/tip``,
``/diagnostics``). The recorder and ``flm simulate --bag`` both write through it. No rclpy."""

from __future__ import annotations

import errno
import sqlite3
from collections.abc import Iterable, Sequence
from contextlib import suppress
from pathlib import Path
from types import TracebackType
from typing import Any

from flm_common import contract

__all__ = ["STORAGES", "BagWriter", "absolute_namespace", "qualified"]

STORAGES = ("mcap", "sqlite3")


def absolute_namespace(namespace: str) -> str:
    """``flm``, ``/flm/`` -> ``/flm``; ``""`` -> ``/``."""
    return "/" + namespace.strip("/")


def qualified(name: str, namespace: str) -> str:
    """A contract topic's fully qualified name in ``namespace`` (``flm``, ``/flm`` or ``/``);
    an absolute name (``/diagnostics``) stays as it is."""
    if name.startswith("/"):
        return name
    return f"{absolute_namespace(namespace).rstrip('/')}/{name}"


class BagWriter:
    """``topics``: the contract's specs, each with the name it is stored under (fully
    qualified). Leaving the context, even by an exception, closes the bag with everything
    written so far."""

    def __init__(self, path: Path, topics: Sequence[tuple[contract.TopicSpec, str]],
                 storage: str = "mcap", custom_data: dict[str, str] | None = None) -> None:
        from flm_common.bag.mcap_writer import McapBagWriter
        from flm_common.bag.topics import bag_qos, mcap_topic, typestore

        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
        self.path = Path(path)
        self.storage = storage
        self.names = [name for _, name in topics]
        self._counts = [0] * len(self.names)
        if storage == "mcap":
            self._mcap: McapBagWriter | None = McapBagWriter(
                self.path, [mcap_topic(spec, name) for spec, name in topics],
                custom_data=custom_data)
            self._sqlite: Any = None
            return
        from rosbags.rosbag2 import StoragePlugin, Writer

        self._mcap = None
        self._sqlite = Writer(self.path, version=Writer.VERSION_LATEST,
                              storage_plugin=StoragePlugin.SQLITE3)
        for key, value in (custom_data or {}).items():
            self._sqlite.set_custom_data(key, value)
        self._sqlite.open()
        self._connections = [self._sqlite.add_connection(
            name, spec.msg_type, typestore=typestore(), offered_qos_profiles=[bag_qos(spec)])
            for spec, name in topics]

    def write_many(self, messages: Iterable[tuple[int, int, bytes]]) -> None:
        """(timestamp [ns], topic index, serialized CDR bytes), in time order."""
        if self._mcap is not None:
            self._mcap.write_many(messages)
            return
        try:
            for ts, index, data in messages:
                self._sqlite.write(self._connections[index], ts, data)
                self._counts[index] += 1
        except sqlite3.Error as exc:  # "database or disk is full": the caller's OSError
            raise OSError(errno.ENOSPC if "full" in str(exc) else errno.EIO,
                          f"sqlite3: {exc}") from exc

    @property
    def counts(self) -> list[int]:
        """Messages written so far, by topic index."""
        return self._mcap.counts if self._mcap is not None else self._counts

    def add_custom_data(self, values: dict[str, str]) -> None:
        """More of the bag's custom_data (MCAP: written into the file at once)."""
        if self._mcap is not None:
            self._mcap.add_custom_data(values)
        else:
            for key, value in values.items():
                self._sqlite.set_custom_data(key, value)

    def flush(self, max_age_s: float = 0.0) -> None:
        """What is written so far to the disk, so that a killed writer leaves it readable
        (flm reindex): MCAP, the pending chunk; sqlite3, a commit and a metadata.yaml of what
        the database holds (with the custom_data)."""
        if self._mcap is not None:
            self._mcap.flush(max_age_s)
            return
        if self._sqlite is None:
            return
        from flm_common.bag.repair import sqlite_metadata, write_metadata

        writer = self._sqlite
        try:
            writer.storage.conn.commit()
            write_metadata(self.path, sqlite_metadata(
                writer.storage.path, writer.custom_data,
                {c.id: writer.counts[c.id] for c in writer.connections},
                (writer.min_timestamp, writer.max_timestamp)))
        except sqlite3.Error as exc:
            raise OSError(errno.EIO, f"sqlite3: {exc}") from exc

    def abort(self) -> None:
        """Close without finishing (after a write error): what reached the disk stays, made
        whole by flm reindex."""
        if self._mcap is not None:
            self._mcap.abort()
        elif self._sqlite is not None:
            writer, self._sqlite = self._sqlite, None
            with suppress(Exception):
                writer.storage.conn.close()

    def close(self) -> None:
        """Finish the bag: summary, footer and metadata.yaml."""
        if self._mcap is not None:
            self._mcap.close()
        elif self._sqlite is not None:
            writer, self._sqlite = self._sqlite, None
            try:
                writer.close()
            except sqlite3.Error as exc:
                raise OSError(errno.EIO, f"sqlite3: {exc}") from exc

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
