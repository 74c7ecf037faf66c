"""The twin's ``flm`` subcommands (filled in by the physics issue)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    del sub
