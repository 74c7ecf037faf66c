"""Serialized ROS messages in bulk, from a template.

At 1 kHz per laser, building one Python message object per sample and serializing it costs more
than the physics or the acquisition behind it. Most of what flm publishes at high rate has a
fixed layout (a Range with a fixed frame id, a JointState with fixed names): only a few scalars
change. A :class:`CdrTemplate` takes one message serialized by the real type support, with
distinct sentinel values in the fields that change, finds where each sentinel sits, and then
writes whole arrays of samples into copies of those bytes. The layout (alignment, padding, string
lengths) is therefore exactly the type support's, never re-derived here. Pure numpy: no rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["CdrTemplate", "Field", "sentinel"]

#: Sentinels for the fields a template fills, by CDR dtype: values no real message carries,
#: distinct per field so that each is found exactly once.
_SENTINEL_BASE = {"<i4": 0x5EC0_0000, "<u4": 0x7A5E_0000, "<f4": 1.0e-30, "<f8": 1.0e-300}


def sentinel(dtype: str, index: int) -> float | int:
    """The value to put in the ``index``-th field of ``dtype`` of a template's prototype."""
    base = _SENTINEL_BASE[dtype]
    if dtype in ("<i4", "<u4"):
        return int(base) + 17 * index + 1
    return float(base) * (1.0 + 0.125 * (index + 1))


@dataclass(frozen=True)
class Field:
    """One field of a message's CDR bytes: its name, numpy dtype and byte offset."""

    name: str
    dtype: str  # numpy dtype of the CDR little-endian encoding: <i4, <u4, <f4, <f8
    offset: int


class CdrTemplate:
    """Fill the named fields of one prototype's serialized bytes with arrays of values."""

    def __init__(self, prototype: bytes, fields: Sequence[tuple[str, str, int]],
                 ends_with_last_field: bool = False) -> None:
        """``prototype``: a message serialized with ``sentinel(dtype, k)`` in field k of each
        dtype; ``fields``: (name, dtype, k) for each field to fill. ``ends_with_last_field``:
        the message's last member is the last field listed, so the message ends with it. Fast-CDR
        sizes a buffer with an empty sequence of doubles in it 8 bytes too long (uninitialized
        bytes at the end, which strict readers such as rosbags refuse); this cuts them off."""
        located: list[Field] = []
        for name, dtype, k in fields:
            pattern = np.array([sentinel(dtype, k)], dtype=dtype).tobytes()
            offset = prototype.find(pattern)
            if offset < 0 or prototype.find(pattern, offset + 1) >= 0:
                raise ValueError(f"field {name!r} ({dtype}, sentinel {k}) is not found exactly "
                                 "once in the prototype")
            located.append(Field(name, dtype, offset))
        self.fields = tuple(located)
        if ends_with_last_field:
            last = located[-1]
            prototype = prototype[:last.offset + np.dtype(last.dtype).itemsize]
        self.size = len(prototype)
        self._template = np.frombuffer(prototype, dtype=np.uint8).copy()

    def encode(self, values: Mapping[str, npt.ArrayLike]) -> list[bytes]:
        """One serialized message per row: ``values`` maps every field name to an array of the
        same length."""
        n = len(np.asarray(values[self.fields[0].name]))
        rows = np.tile(self._template, (n, 1))
        for f in self.fields:
            column = np.ascontiguousarray(np.asarray(values[f.name]).astype(f.dtype))
            if column.shape != (n,):
                raise ValueError(f"field {f.name!r}: expected {n} values, got {column.shape}")
            width = column.itemsize
            rows[:, f.offset:f.offset + width] = column.view(np.uint8).reshape(n, width)
        flat = rows.tobytes()
        size = self.size
        return [flat[i * size:(i + 1) * size] for i in range(n)]


    def decode(self, rows: Sequence[bytes]) -> dict[str, npt.NDArray[Any]]:
        """The fields of serialized messages with this template's layout, as columns. Rows
        may be longer than the template (Fast-CDR's trailing bytes), never shorter."""
        size = self.size
        if any(len(r) < size for r in rows):
            raise ValueError("a message is shorter than the template: another layout")
        flat = b"".join(r if len(r) == size else r[:size] for r in rows)
        return self.decode_table(np.frombuffer(flat, dtype=np.uint8).reshape(len(rows), size))

    def decode_table(self, table: npt.NDArray[np.uint8]) -> dict[str, npt.NDArray[Any]]:
        """:meth:`decode` of messages already packed as an (n, size >= template size) array."""
        if table.ndim != 2 or table.shape[1] < self.size:
            raise ValueError("a message is shorter than the template: another layout")
        rows = table
        out = {}
        for f in self.fields:
            width = np.dtype(f.dtype).itemsize
            out[f.name] = np.ascontiguousarray(rows[:, f.offset:f.offset + width]).view(
                f.dtype).reshape(len(rows))
        return out
