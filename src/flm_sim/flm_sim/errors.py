"""flm_sim's errors: a configuration, a simulation, a calibration or a sweep that cannot be done."""

from __future__ import annotations

__all__ = ["CalibrationError", "ConfigError", "SimulationError", "SweepError"]


class CalibrationError(ValueError):
    """The data cannot determine the requested parameters; the message says why."""


class SimulationError(RuntimeError):
    """The integration failed (no convergence or a non-finite state): the message says where."""


class ConfigError(ValueError):
    """An invalid twin parameter; the message names the parameter and its allowed range."""


class SweepError(ValueError):
    """A sweep that cannot be run as given (an unknown parameter, a bad range)."""
