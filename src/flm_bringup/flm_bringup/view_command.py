"""``flm view``: the running graph (or a bag, ``--bag``) served over the Foxglove WebSocket
protocol (flm_bringup.foxglove_view), for a venv without RViz or foxglove_bridge. Closed like
the bringup: it listens on 127.0.0.1 and discovers on this host only, unless
``--open-network``."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers

__all__ = ["register_view"]


def register_view(sub: SubParsers) -> None:
    """Add ``flm view`` to the command line."""
    p = sub.add_parser("view", help="serve the running rig or twin (or a bag) to Foxglove "
                                    "over its WebSocket protocol")
    p.add_argument("--bag", type=Path, help="serve this bag instead of the running graph")
    p.add_argument("--namespace", default="flm", help="the bringup's namespace (flm)")
    p.add_argument("--port", type=int, default=8765,
                   help="the WebSocket port (8765, Foxglove's default; 0: any free one)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="(--bag) times the recorded pace; 0: all at once (1). The bag plays "
                        "once a client has subscribed")
    p.add_argument("--open-network", action="store_true",
                   help="listen on every interface and discover beyond this host; default: "
                        "this host only")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.set_defaults(func=_view)


def _view(args: argparse.Namespace) -> int:
    import importlib.util

    if importlib.util.find_spec("foxglove") is None:
        raise CliError("flm view needs foxglove-sdk: pip install foxglove-sdk")
    if not 0 <= args.port <= 65535:
        raise CliError(f"--port must be 0-65535, got {args.port}")
    if not (args.speed >= 0.0):
        raise CliError(f"--speed must be >= 0, got {args.speed}")
    from flm_bringup.bringup import network_environment
    from flm_bringup.foxglove_view import LOCALHOST, FoxgloveView, play_bag, served_name
    from flm_common.bag.reader import BagError, open_bag

    try:  # a bag that cannot be read is said before anything is served
        bag = open_bag(args.bag) if args.bag is not None else None
    except BagError as exc:
        raise CliError(str(exc)) from exc
    env, warnings = network_environment(args.open_network)
    os.environ.update(env)
    for warning in warnings:
        if args.bag is None:
            print(f"flm view: warning: {warning}", file=sys.stderr)
    host = "0.0.0.0" if args.open_network else LOCALHOST
    try:
        view = FoxgloveView(f"/{args.namespace.strip('/')}", host, args.port,
                            say=lambda text: print(f"flm view: warning: {text}",
                                                   file=sys.stderr, flush=True))
    except Exception as exc:  # foxglove-sdk raises its own errors for a port in use
        raise CliError(f"cannot serve on {host}:{args.port}: {exc}") from exc
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.set())
    if args.duration is not None:
        threading.Timer(args.duration, stop.set).start()
    source = (f"bag {args.bag} (plays when a client subscribes)" if args.bag
              else f"the graph in /{args.namespace.strip('/')}")
    print(f"flm view: serving on ws://{host}:{view.port} (Foxglove: Open connection, Foxglove "
          f"WebSocket, ws://localhost:{view.port}); {source}; Ctrl-C stops", flush=True)
    view.publish_static()
    try:
        if bag is not None:
            from flm_common.clock import SYSTEM_CLOCK

            try:
                served = play_bag(view, bag, SYSTEM_CLOCK, args.speed,
                                  lambda: not stop.is_set())
            except BagError as exc:
                raise CliError(str(exc)) from exc
            print(f"flm view: served {served} messages of {args.bag}; still serving the "
                  "description (Ctrl-C stops)", flush=True)
            stop.wait()
        else:
            _serve_graph(view, args.namespace, stop)
    finally:
        view.close()
    per_topic = ", ".join(f"{served_name(t, view.namespace)} {n}"
                          for t, n in sorted(view.served.items()))
    behind = sum(view.slow_clients.events.values())
    print(f"flm view: served {view.messages} messages ({per_topic or 'none'}); "
          f"{behind} times a client fell behind", flush=True)
    return 0


def _serve_graph(view: Any, namespace: str, stop: threading.Event) -> None:
    """Every viewed contract topic of the graph, its bytes as they arrive (no decoding), as the
    recorder subscribes: raw, each with a history ``READER_HISTORY`` deep, spun by an
    EventsExecutor (a SingleThreadedExecutor served 17 % of the 1 kHz lasers on a busy
    machine)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from flm_bringup.foxglove_view import VIEWED
    from flm_common.ros_qos import message_class, reader_qos

    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("flm_view", namespace=f"/{namespace.strip('/')}")
        clock = node.get_clock()

        def keeper(topic: str) -> Any:
            def keep(data: bytes) -> None:
                view.log(topic, data, clock.now().nanoseconds)
            return keep

        for spec in VIEWED:
            node.create_subscription(message_class(spec.msg_type), spec.name,
                                     keeper(spec.name), reader_qos(spec), raw=True)
        executor = EventsExecutor()
        executor.add_node(node)
        # spin_once in a loop, not spin(): the stop comes from a signal handler or a timer,
        # and an EventsExecutor's spin() is not woken by either
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
