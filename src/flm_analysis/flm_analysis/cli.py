"""The ``flm`` command line: one entry point, subcommands contributed by each flm package."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from flm_driver.cli_support import CliError

#: Each module has ``register(subparsers)``; heavy imports stay inside the command functions so
#: that ``flm --help`` is instant.
COMMAND_MODULES = ("flm_driver.cli_commands", "flm_sim.cli_commands", "flm_analysis.cli_commands")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flm", description="Offline tools of flm, the cable-stiffened flexible link rig.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"flm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
