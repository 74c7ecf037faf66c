"""flm_sensors's errors: what goes wrong between the PC and the DAQ or the lasers."""

from __future__ import annotations

__all__ = ["BackendError", "BackendUnplugged"]


class BackendError(RuntimeError):
    """The backend cannot run: the message says why and what to do."""


class BackendUnplugged(BackendError):
    """Its device went away (EIO, a closed port): reopen when it is back."""
