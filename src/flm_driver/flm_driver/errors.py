"""flm_driver's errors: what goes wrong between the PC and the servo, and in the driver."""

from __future__ import annotations

__all__ = ["BusError", "BusUnplugged", "SupervisorError"]


class BusError(RuntimeError):
    """A transaction failed (no reply, bad CRC, an error in the status)."""


class BusUnplugged(BusError):
    """The port itself failed (EIO): the adapter is gone."""


class SupervisorError(RuntimeError):
    """The driver could not configure or activate the servo; the message says why."""
