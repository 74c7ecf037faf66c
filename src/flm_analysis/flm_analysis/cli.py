"""The ``flm`` command line: one entry point, subcommands contributed by each flm package."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from flm_common.cli_support import CliError, flm_version

#: Each module has ``register(subparsers)``; heavy imports stay inside the command functions so
#: that ``flm --help`` is instant.
COMMAND_MODULES = ("flm_driver.cli_commands", "flm_sim.cli_commands", "flm_analysis.cli_commands")
#: the exit status of a command whose reader went away (``flm info BAG | head``), as a shell
#: reports a process ended by SIGPIPE
BROKEN_PIPE = 141


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flm", description="Offline tools of flm, the cable-stiffened flexible link rig.")
    parser.add_argument("--version", action="version", version=f"flm {flm_version()}")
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
    except BrokenPipeError:
        # the rest of the output has nowhere to go; say nothing more, not even at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
