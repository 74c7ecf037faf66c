"""A sweep's table on disk: ``OUT/results.parquet`` (pyarrow) and, while it runs, one part file
per finished batch in ``OUT/parts/``, each written whole (a temporary file renamed), so a run
killed at any moment leaves every finished configuration on disk and no half-written file
among them. A rerun reads both and runs only the configurations not yet in them.

The settings the rows were made with (preset, overrides, move, settle time) are in each file's
schema metadata (``flm.sweep``): rows made with other settings are not mixed in (an error names
the folder). Columns: the swept parameters by dotted name, flm_sim.sweep.cases.OUTPUTS, ``error``
(empty when the configuration ran) and ``key`` (the configuration's identity).
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from flm_sim.sweep.cases import SweepError

__all__ = ["METADATA_KEY", "PARTS", "RESULTS", "SweepStore", "settings_of"]

RESULTS = "results.parquet"
PARTS = "parts"
METADATA_KEY = b"flm.sweep"


class SweepStore:
    """The sweep's Parquet table in parts, one per batch, so that an interrupted sweep resumes."""

    def __init__(self, out: Path, fingerprint: str) -> None:
        self.out = Path(out)
        self.fingerprint = fingerprint
        self.parts = self.out / PARTS
        self.warnings: list[str] = []

    def _files(self) -> list[Path]:
        files = sorted(self.parts.glob("*.parquet")) if self.parts.is_dir() else []
        results = self.out / RESULTS
        return [results, *files] if results.exists() else files

    def read_rows(self) -> list[dict[str, Any]]:
        """Every row on disk, once per key (a part and the results may both hold one)."""
        rows: dict[str, dict[str, Any]] = {}
        for path in self._files():
            try:
                table = pq.read_table(path)
            except (OSError, pa.ArrowException) as exc:
                # a damaged part costs its configurations a rerun, never a wrong row
                self.warnings.append(f"{path} is unreadable ({exc}); its configurations run "
                                     "again")
                continue
            made_with = (table.schema.metadata or {}).get(METADATA_KEY, b"").decode()
            if made_with != self.fingerprint:
                raise SweepError(
                    f"{self.out} holds a sweep made with other settings ({made_with or 'none'}); "
                    f"these are {self.fingerprint}: give another --out")
            for row in table.to_pylist():
                rows[row["key"]] = row
        return list(rows.values())

    def done_keys(self) -> set[str]:
        """The keys of the cases already in the table."""
        return {row["key"] for row in self.read_rows()}

    def _write(self, rows: Sequence[Mapping[str, Any]], path: Path) -> None:
        table = pa.Table.from_pylist(list(rows))
        table = table.replace_schema_metadata({METADATA_KEY: self.fingerprint.encode()})
        tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
        pq.write_table(table, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)

    def add(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """A finished batch, on disk before the call returns."""
        if not rows:
            return
        self.parts.mkdir(parents=True, exist_ok=True)
        self._write(rows, self.parts / f"batch-{uuid.uuid4().hex}.parquet")

    def finish(self, order: Iterable[str]) -> list[dict[str, Any]]:
        """Merge everything into results.parquet, rows in ``order`` (the design's), then any
        earlier rows not in this design; the parts go once the merge is on disk."""
        parts = [p for p in self._files() if p.parent == self.parts]
        rows = {row["key"]: row for row in self.read_rows()}
        ordered = [rows.pop(key) for key in order if key in rows]
        ordered += list(rows.values())
        self.out.mkdir(parents=True, exist_ok=True)
        if ordered:
            self._write(ordered, self.out / RESULTS)
        for part in parts:
            part.unlink(missing_ok=True)
        if self.parts.is_dir() and not any(self.parts.iterdir()):
            self.parts.rmdir()
        return ordered


def settings_of(path: Path) -> dict[str, Any]:
    """The settings a results table was made with."""
    meta = pq.read_schema(path).metadata or {}
    stored: dict[str, Any] = json.loads(meta.get(METADATA_KEY, b"{}").decode())
    return stored
