"""flm_bringup's ``flm`` subcommands: ``flm bringup`` (the rig's or the twin's nodes, as the launch
files run them), ``flm move`` (hub/move on a running bringup), ``flm view`` (Foxglove) and
``flm security-policy``."""

from __future__ import annotations

import argparse
from pathlib import Path

from flm_common.assignments import split_assignment
from flm_common.cli_support import CliError, SubParsers

__all__ = ["register_bringup", "register_move", "register_security_policy"]


def register_move(sub: SubParsers) -> None:
    """``flm move``."""
    p = sub.add_parser("move", help="run hub/move on a running bringup (arming it with --arm)")
    p.add_argument("--namespace", default="flm", help="the bringup's namespace (flm)")
    p.add_argument("--arm", action="store_true", help="call hub/enable true first")
    p.add_argument("--no-wait", action="store_true", help="do not wait for the move's end")
    p.add_argument("--open-network", action="store_true",
                   help="discover beyond this host (as flm bringup --open-network)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="seconds to wait for each answer, outcome and the move's end (10)")
    p.add_argument("--discovery-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to look for the bringup's services and topics (10)")
    p.add_argument("--target-deg", type=float,
                   help="this move instead of the node's move.*: target hub angle [deg] "
                        "(with --duration; sent on hub/trajectory)")
    p.add_argument("--duration", type=float, help="the move's duration [s] (with --target-deg)")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="N trials, each from the same start (a move back between them; with "
                        "the recorder's per_move each is a bag of its own)")
    p.add_argument("--pause", type=float, default=2.0, metavar="S",
                   help="seconds of rest after each move, for the vibration to die out (2)")
    p.add_argument("--controller", action="store_true",
                   help="controlled moves: the bringup's vibration_controller (flm bringup "
                        "--controller GAINS) corrects them; prints how its stream went")
    p.set_defaults(func=_move)


def register_security_policy(sub: SubParsers) -> None:
    """``flm security-policy``."""
    p = sub.add_parser("security-policy",
                       help="the SROS2 access-control policy of the rig's nodes")
    p.add_argument("--out", type=Path, help="write it here instead of printing it")
    p.add_argument("--namespace", default="flm", help="the bringup's namespace (flm)")
    p.set_defaults(func=_security_policy)


def register_bringup(sub: SubParsers) -> None:
    """``flm bringup``."""
    p = sub.add_parser("bringup", help="run the rig's or the twin's nodes (and the recorder)")
    p.add_argument("kind", choices=("rig", "twin"),
                   help="rig: hub_driver and daq on the hardware (or flm emulate); twin: the "
                        "simulated rig")
    p.add_argument("--namespace", default="flm", help="namespace of every node (flm)")
    p.add_argument("--config-dir", type=Path,
                   help="folder with hub_driver.yaml / daq.yaml / twin.yaml to use")
    p.add_argument("--bag", default="", help="bag path (default: bags/flm_<UTC time>)")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
    p.add_argument("--setup", type=Path, metavar="FILE",
                   help="rig: the set-up file (cable pairs, payload, ...; docs/setup.md) the "
                        "recorder stores with every bag")
    p.add_argument("--open-network", action="store_true",
                   help="let other hosts discover (and command) the nodes; default: this host")
    p.add_argument("--set", dest="sets", action="append", default=[],
                   metavar="NODE.PARAM=VALUE", help="a node parameter, e.g. twin.cable_pairs=2")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.add_argument("--controller", type=Path, metavar="GAINS",
                   help="run the vibration_controller with this gain file (flm control "
                        "design) and make the hub's moves controlled (stream.enabled)")
    p.set_defaults(func=_bringup)



def _bringup(args: argparse.Namespace) -> int:
    import os
    import signal
    import sys
    import threading
    import time

    from flm_bringup.bringup import Supervisor, network_environment, plan

    overrides: dict[str, dict[str, str]] = {}
    for item in args.sets:
        pair = split_assignment(item)
        node, dot, param = pair[0].partition(".") if pair else ("", "", "")
        if pair is None or not dot or not param:
            raise CliError(f"--set {item!r} is not NODE.PARAM=VALUE")
        overrides.setdefault(node, {})[param] = pair[1]
    from flm_bringup.bringup import NO_DESCRIPTION, robot_state_publisher_available

    description = robot_state_publisher_available()
    from flm_common.rig_setup import SetupError

    try:
        nodes = plan(args.kind, args.bag, not args.no_record, args.config_dir, overrides,
                     description, args.setup, args.controller)
    except SetupError as exc:
        raise CliError(str(exc)) from exc
    env, warnings = network_environment(args.open_network)
    if not description:
        print(f"flm bringup: {NO_DESCRIPTION}", file=sys.stderr)
    for warning in warnings:
        print(f"flm bringup: warning: {warning}", file=sys.stderr)
    supervisor = Supervisor(nodes, args.namespace, env)
    supervisor.start()
    print(f"flm bringup {args.kind}: {', '.join(n.executable for n in nodes)} in /"
          f"{args.namespace} (Ctrl-C stops them)", flush=True)
    if args.duration is not None:
        def later() -> None:
            time.sleep(args.duration)
            os.kill(os.getpid(), signal.SIGTERM)

        threading.Thread(target=later, daemon=True).start()
    return supervisor.wait()



def _move(args: argparse.Namespace) -> int:
    from flm_bringup.move_client import move

    return move(args.namespace, args.arm, not args.no_wait, args.open_network, args.timeout,
                args.target_deg, args.duration, args.repeat, args.pause, args.controller,
                args.discovery_timeout)



def _security_policy(args: argparse.Namespace) -> int:
    from flm_bringup.security_policy import policy_xml

    text = policy_xml(args.namespace)
    if args.out is None:
        print(text, end="")
        return 0
    try:
        args.out.write_text(text)
    except OSError as exc:
        raise CliError(f"cannot write {args.out}: {exc}") from exc
    print(f"wrote {args.out}")
    return 0


