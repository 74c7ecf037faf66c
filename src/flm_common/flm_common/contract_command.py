"""``flm contract``: print the interface contract (docs/contract.md's table) as Markdown or JSON."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from typing import Any

from flm_common import contract
from flm_common.cli_support import SubParsers, show

__all__ = ["contract_result", "contract_text", "register"]


def register(sub: SubParsers) -> None:
    """Add ``flm contract`` to the command line."""
    p = sub.add_parser("contract", help="print the interface contract (topics, services, ...)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    return show(contract_result(), args.json, contract_text)


def contract_text(result: Mapping[str, Any]) -> str:
    """docs/contract.md's interface table (made from the same contract module as the data)."""
    return contract.contract_markdown().rstrip("\n")


def contract_result() -> dict[str, Any]:
    """The contract as data: what ``--json`` prints; its text view is docs/contract.md's table."""
    return {"namespace": contract.NAMESPACE, "joint": contract.JOINT_NAME,
            "topics": [dataclasses.asdict(t) for t in contract.TOPICS],
            "services": [dataclasses.asdict(s) for s in contract.SERVICES],
            "frames": [dataclasses.asdict(f) for f in contract.FRAMES],
            "executables": [dataclasses.asdict(e) for e in contract.EXECUTABLES]}
