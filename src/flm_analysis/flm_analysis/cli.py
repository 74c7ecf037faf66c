"""The ``flm`` command line: one executable, its verbs contributed by each flm package, one entry
point a verb, loaded only when it runs."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterable, Sequence
from importlib.metadata import EntryPoint, entry_points

from flm_common.cli_support import CliError, flm_version

__all__ = ["BROKEN_PIPE", "ENTRY_POINTS", "build_parser", "main", "verb_in", "verbs"]

#: Each flm package names its verbs in its setup.py under this entry-point group, one entry
#: point a verb (the verb's name = the entry point's, its ``register(subparsers)`` the value),
#: as ros2cli's verbs are. Only the verb that runs is loaded: ``flm --help`` imports none of
#: their modules.
ENTRY_POINTS = "flm.verbs"
#: the exit status of a command whose reader went away (``flm info BAG | head``), as a shell
#: reports a process ended by SIGPIPE
BROKEN_PIPE = 141


def verbs() -> dict[str, EntryPoint]:
    """Every installed verb's entry point, by name (none loaded)."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINTS)}


def verb_in(argv: Sequence[str], known: Iterable[str]) -> str | None:
    """The verb a command line names: its first word that is not an option of flm's own."""
    words = [a for a in argv if not a.startswith("-")]
    return words[0] if words and words[0] in set(known) else None


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The parser of ``flm``: every verb named (from the entry points, none loaded), and the one
    ``argv`` runs registered in full (its module loaded now)."""
    found = verbs()
    if not found:
        raise SystemExit(f"flm: no commands: nothing is registered under the entry-point group "
                         f"{ENTRY_POINTS!r}; reinstall the flm packages (make env, or colcon "
                         "build)")
    parser = argparse.ArgumentParser(
        prog="flm", description="Offline tools of flm, the cable-stiffened flexible link rig.",
        epilog="flm VERB --help: what a verb does and its options")
    parser.add_argument("--version", action="version", version=f"flm {flm_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="VERB",
                                title="verbs", description=", ".join(sorted(found)))
    wanted = verb_in(argv, found)
    for name in sorted(found):
        if name == wanted:
            found[name].load()(sub)
        else:  # named only: `flm --help` and a misspelt verb's message list it
            sub.add_parser(name, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``flm``: run the verb the arguments name; the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(words).parse_args(words)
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
