"""Small pieces every ``flm`` subcommand shares: the user-error type and result printing.

A command computes one result (a dict of plain values, numbers in SI units) and shows it in one
of two views of the same data: JSON (``--json``) or the text a person reads, made from that
dict alone (:func:`show`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping
from importlib.metadata import PackageNotFoundError, version
from typing import Any, TypeAlias

from flm_common.errors import CliError

__all__ = ["CliError", "SubParsers", "emit_json", "flm_version", "jsonable", "show"]

#: the ``flm`` command line's subparsers, to which each verb's ``register`` adds its parser
SubParsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


def flm_version() -> str:
    """The installed suite's version (its packages are released together)."""
    try:
        return version("flm_analysis")
    except PackageNotFoundError:
        return "unknown"


def jsonable(value: Any) -> Any:
    """``value`` with non-finite floats as null and paths and numpy scalars as JSON types."""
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
    """Print ``result`` as JSON on stdout."""
    json.dump(jsonable(result), sys.stdout, indent=1)
    sys.stdout.write("\n")


def show(result: Mapping[str, Any], as_json: bool,
         text: Callable[[Mapping[str, Any]], str]) -> int:
    """Print a command's result as JSON or as ``text(result)``; the command's exit status 0."""
    if as_json:
        emit_json(dict(result))
    else:
        print(text(result))
    return 0
