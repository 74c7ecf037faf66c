"""``flm contract``: print the interface contract (the README's table) as Markdown or JSON."""

from __future__ import annotations

import argparse
import dataclasses

from flm_common import contract
from flm_common.cli_support import emit_json

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("contract", help="print the interface contract (topics, services, ...)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.json:
        emit_json({
            "namespace": contract.NAMESPACE,
            "joint": contract.JOINT_NAME,
            "topics": [dataclasses.asdict(t) for t in contract.TOPICS],
            "services": [dataclasses.asdict(s) for s in contract.SERVICES],
            "frames": [dataclasses.asdict(f) for f in contract.FRAMES],
            "executables": [dataclasses.asdict(e) for e in contract.EXECUTABLES],
        })
    else:
        print(contract.contract_markdown(), end="")
    return 0
