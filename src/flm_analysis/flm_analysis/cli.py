"""The ``flm`` command line: one entry point, subcommands contributed by each flm package."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points

from flm_common.cli_support import CliError, flm_version

__all__ = ["BROKEN_PIPE", "ENTRY_POINTS", "build_parser", "command_registers", "main"]

#: Each flm package names its commands' ``register(subparsers)`` in its setup.py under this
#: entry-point group; heavy imports stay inside the command functions so that ``flm --help`` is
#: instant.
ENTRY_POINTS = "flm.commands"
#: the exit status of a command whose reader went away (``flm info BAG | head``), as a shell
#: reports a process ended by SIGPIPE
BROKEN_PIPE = 141


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flm", description="Offline tools of flm, the cable-stiffened flexible link rig.")
    parser.add_argument("--version", action="version", version=f"flm {flm_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    registers = command_registers()
    if not registers:
        raise SystemExit(f"flm: no commands: nothing is registered under the entry-point group "
                         f"{ENTRY_POINTS!r}; reinstall the flm packages (make env, or colcon "
                         "build)")
    for _, register in registers:
        register(sub)
    return parser


def command_registers() -> list[tuple[str, Callable[[argparse._SubParsersAction], None]]]:
    """Every package's command families, in a fixed order (by name)."""
    found = {ep.name: ep for ep in entry_points(group=ENTRY_POINTS)}
    return [(name, found[name].load()) for name in sorted(found)]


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
