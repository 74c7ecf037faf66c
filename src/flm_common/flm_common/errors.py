"""flm_common's errors: each says what is wrong and what to do, in one line a user can act on."""

from __future__ import annotations

__all__ = ["BagError", "CliError", "MoveRejected", "ParameterError", "StartupError"]


class BagError(RuntimeError):
    """A bag that cannot be analysed; the message says which and why."""


class CliError(Exception):
    """A problem with the user's input: printed as one line, exit status 2, no traceback."""


class MoveRejected(ValueError):
    """A move command that must not run; ``str(exc)`` is the message returned to the caller."""


class StartupError(RuntimeError):
    """A node cannot start with its parameters; the message says which and why."""


class ParameterError(ValueError):
    """A parameter value that cannot be used; the message names the parameter."""
