"""flm_analysis's ``flm`` subcommands: ``flm demo`` (the paper's study on the twin), ``flm compare``
and ``flm info`` (bags)."""

from __future__ import annotations

import argparse
from pathlib import Path

from flm_common.cli_support import CliError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the paper's study on the twin, written up under --out")
    p.add_argument("--out", type=Path, default=Path("out"), help="output folder (out)")
    p.add_argument("--preset", default="nominal", help="physical preset of the moves")
    p.add_argument("--namespace", default="flm",
                   help="the namespace the bags' topics are stored under (flm)")
    p.set_defaults(func=_demo)
    register_bag_commands(sub)
    register_bringup(sub)
    p = sub.add_parser("move", help="run hub/move on a running bringup (arming it with --arm)")
    p.add_argument("--namespace", default="flm", help="the bringup's namespace (flm)")
    p.add_argument("--arm", action="store_true", help="call hub/enable true first")
    p.add_argument("--no-wait", action="store_true", help="do not wait for the move's end")
    p.add_argument("--open-network", action="store_true",
                   help="discover beyond this host (as flm bringup --open-network)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="seconds to wait for each service and for the move (10)")
    p.add_argument("--target-deg", type=float,
                   help="this move instead of the node's move.*: target hub angle [deg] "
                        "(with --duration; sent on hub/trajectory)")
    p.add_argument("--duration", type=float, help="the move's duration [s] (with --target-deg)")
    p.set_defaults(func=_move)
    p = sub.add_parser("security-policy",
                       help="the SROS2 access-control policy of the rig's nodes")
    p.add_argument("--out", type=Path, help="write it here instead of printing it")
    p.add_argument("--namespace", default="flm", help="the bringup's namespace (flm)")
    p.set_defaults(func=_security_policy)


def _security_policy(args: argparse.Namespace) -> int:
    from flm_analysis.security_policy import policy_xml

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


def _move(args: argparse.Namespace) -> int:
    from flm_analysis.move_client import move

    return move(args.namespace, args.arm, not args.no_wait, args.open_network, args.timeout,
                args.target_deg, args.duration)


def _demo(args: argparse.Namespace) -> int:
    from flm_analysis.twin_study import run_study
    from flm_sim.config import ConfigError, preset
    from flm_sim.kernel_cache import ensure_compiled

    ensure_compiled()
    try:
        base = preset(args.preset)
    except ConfigError as exc:
        raise CliError(str(exc)) from exc
    from flm_analysis.compare import load_runs, write_report
    from flm_analysis.run_metrics import metrics
    from flm_analysis.twin_study import record_bags

    try:
        study = run_study(args.out, base, args.preset)
        bags = record_bags(args.out, args.preset, namespace=args.namespace)
        runs = load_runs(bags)
        write_report(runs, [metrics(r) for r in runs], args.out / "compare")
        with (args.out / "report.md").open("a") as report:
            report.write(f"\n## The same moves as bags\n\nEach run as the twin publishes it, "
                         f"one bag per run in `bags/` ({len(bags)} bags, MCAP), compared by "
                         "`flm compare bags/*` in [compare/report.md](compare/report.md).\n")
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    print(f"done in {study.wall_s:.1f} s: {args.out / 'report.md'} "
          f"({len(study.figures)} figures, {len(study.runs)} runs, {len(bags)} bags compared "
          f"in {args.out / 'compare'})")
    return 0


def register_bringup(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bringup", help="run the rig's or the twin's nodes (and the recorder)")
    p.add_argument("kind", choices=("rig", "twin"),
                   help="rig: hub_driver and daq on the hardware (or flm emulate); twin: the "
                        "simulated rig")
    p.add_argument("--namespace", default="flm", help="namespace of every node (flm)")
    p.add_argument("--config-dir", type=Path,
                   help="folder with hub_driver.yaml / daq.yaml / twin.yaml to use")
    p.add_argument("--bag", default="", help="bag path (default: bags/flm_<UTC time>)")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
    p.add_argument("--open-network", action="store_true",
                   help="let other hosts discover (and command) the nodes; default: this host")
    p.add_argument("--set", dest="sets", action="append", default=[],
                   metavar="NODE.PARAM=VALUE", help="a node parameter, e.g. twin.cable_pairs=2")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.set_defaults(func=_bringup)


def _bringup(args: argparse.Namespace) -> int:
    import os
    import signal
    import sys
    import threading
    import time

    from flm_analysis.bringup import Supervisor, network_environment, plan

    overrides: dict[str, dict[str, str]] = {}
    for item in args.sets:
        key, sep, value = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or not param:
            raise CliError(f"--set {item!r} is not NODE.PARAM=VALUE")
        overrides.setdefault(node, {})[param] = value
    nodes = plan(args.kind, args.bag, not args.no_record, args.config_dir, overrides)
    env, warnings = network_environment(args.open_network)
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


def register_bag_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="compare recorded moves (bags): table, report, JSON")
    p.add_argument("bags", nargs="+", type=Path, help="bag folders (or .mcap files)")
    p.add_argument("--out", type=Path, default=Path("out/compare"),
                   help="where report.md, compare.png and compare.json go (out/compare)")
    p.add_argument("--json", action="store_true", help="print the JSON instead of the table")
    p.add_argument("--against-twin", action="store_true",
                   help="compare each bag with the twin running the bag's own move (parameters "
                        "from the bag's stored configuration, else --preset)")
    p.add_argument("--preset", default="nominal",
                   help="the twin's preset when the bag stores none (nominal)")
    p.set_defaults(func=_compare)
    p = sub.add_parser("info", help="a bag's topics, counts, rates, gaps and run configuration")
    p.add_argument("bag", type=Path, help="a bag folder (or its .mcap file)")
    p.add_argument("--json", action="store_true", help="as JSON")
    p.set_defaults(func=_info)


def _compare(args: argparse.Namespace) -> int:
    from flm_common.cli_support import emit_json

    from flm_analysis.bag_reader import BagError
    from flm_analysis.compare import load_runs, table, write_report
    from flm_analysis.run_metrics import metrics

    try:
        runs = load_runs(args.bags)
        if args.against_twin:
            from flm_analysis.against_twin import twin_runs
            from flm_sim.kernel_cache import ensure_compiled

            ensure_compiled()
            runs = [r for pair in zip(runs, twin_runs(runs, args.out / "twin", args.preset),
                                      strict=True) for r in pair]
    except BagError as exc:
        raise CliError(str(exc)) from exc
    results = [metrics(r) for r in runs]
    try:
        report = write_report(runs, results, args.out)
    except OSError as exc:
        raise CliError(f"cannot write under {args.out}: {exc}") from exc
    if args.json:
        emit_json(report)
    else:
        print(table(runs, results))
        print(f"\nreport: {args.out / 'report.md'}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from flm_common.cli_support import emit_json

    from flm_analysis.bag_info import bag_info, info_text
    from flm_analysis.bag_reader import BagError

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise CliError(str(exc)) from exc
    if args.json:
        emit_json(info)
    else:
        print(info_text(info))
    return 0
