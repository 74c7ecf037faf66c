"""flm_analysis's errors (a bag that cannot be read is flm_common.bag.reader.BagError)."""

from __future__ import annotations

__all__ = ["RecordingError"]


class RecordingError(RuntimeError):
    """The recorder cannot make its bag: the message says why and what to do."""
