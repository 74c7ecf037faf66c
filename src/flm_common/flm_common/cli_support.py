"""Small pieces every ``flm`` subcommand shares: the user-error type and result printing."""

from __future__ import annotations

import json
import math
import sys
from importlib.metadata import PackageNotFoundError, version
from typing import Any


def flm_version() -> str:
    """The installed suite's version (its packages are released together)."""
    try:
        return version("flm_analysis")
    except PackageNotFoundError:
        return "unknown"


class CliError(Exception):
    """A problem with the user's input: printed as one line, exit status 2, no traceback."""


def jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return jsonable(value.tolist())
    return value


def emit_json(result: dict[str, Any]) -> None:
    json.dump(jsonable(result), sys.stdout, indent=1)
    sys.stdout.write("\n")
