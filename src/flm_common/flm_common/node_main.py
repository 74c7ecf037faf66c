"""The one main() of every flm node: init, spin, clean shutdown on Ctrl-C or external shutdown.

Exit status: 0 after a clean stop; 1 when the node cannot start with its parameters (one line
``error: ...``); 2 when the command line's ``--ros-args`` are malformed (one line, as a usage
error), e.g. ``-p serial.port:=`` with no value.

A node that must outlast the others at a stop (the recorder: `ros2 launch` sends every process
SIGINT at once, and the sources' last messages come after it) runs with ``graceful_stop``: the
first SIGINT or SIGTERM only asks it to stop, and it spins on until its ``ready_to_stop`` says
so; a second signal stops it at once."""

from __future__ import annotations

import os
import re
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
import rclpy.utilities
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from flm_common.errors import StartupError

__all__ = ["USAGE_ERROR", "StartupError", "parameter_usage", "quiet_interrupts", "run_node"]

#: exit status of a malformed command line (argparse's)
USAGE_ERROR = 2


def _init(argv: list[str], own_signals: bool = False) -> str | None:
    """rclpy.init (``own_signals``: without rclpy's SIGINT/SIGTERM handlers); on malformed ROS
    arguments the reason in one line (rcl also logs its own 'Failed to parse global arguments'
    line to stderr, which is held back then)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO
                       if own_signals else SignalHandlerOptions.ALL)
            error = None
        except RCLError as exc:
            error = str(exc)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        if error is None:
            sys.stderr.buffer.write(held.read())
            sys.stderr.flush()
    if error is None:
        return None
    # "failed to initialize rcl: Couldn't parse ...: '-p x:='. Error: ..., at arguments.c:352"
    reason = re.sub(r"^failed to initialize rcl: ", "", error)
    return re.split(r"\. Error: |, at /", reason)[0]


def quiet_interrupts(hook: Callable[[Any], object]) -> Callable[[Any], object]:
    """``sys.unraisablehook`` that lets a KeyboardInterrupt which lands where Python cannot
    raise it (a finalizer, the lock callback of a module being imported) pass without a word:
    a Ctrl-C while a node is still being built printed "Exception ignored in:
    <function _get_module_lock...> Traceback ... KeyboardInterrupt" (make test, the recorder,
    2026-12-15). The stop itself follows: rclpy's own handler shuts the context down. Every
    other unraisable exception goes to ``hook``."""
    def unraisable(info: Any) -> object:
        if isinstance(info.exc_value, KeyboardInterrupt):
            return None
        return hook(info)
    return unraisable


class _StopRequests:
    """SIGINT and SIGTERM counted instead of raising: the graceful stop's own handlers."""

    def __init__(self) -> None:
        self.count = 0
        self.first: float | None = None  # time.monotonic() of the first
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.count += 1
        if self.first is None:
            self.first = time.monotonic()

    def done(self, node: Any) -> bool:
        """Whether to stop spinning now: a second request, or the node ready after the
        first."""
        if self.first is None:
            return False
        return self.count > 1 or bool(node.ready_to_stop(time.monotonic() - self.first))


class _Interrupts:
    """Python's SIGINT handler (KeyboardInterrupt), which also notes that the signal came: a
    Ctrl-C that lands inside rclpy's C++ while it converts a message for a callback comes out
    of ``spin_once`` as pybind11's RuntimeError ("Unable to convert call argument '0' to
    Python object", the compare node under make test-repeat LOAD=2), not as the
    KeyboardInterrupt it was: a stop all the same."""

    def __init__(self) -> None:
        self.came = False
        signal.signal(signal.SIGINT, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.came = True
        raise KeyboardInterrupt


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             usage: str | None = None, executor: Callable[[], Executor] | None = None,
             graceful_stop: bool = False) -> int:
    """Spin the node ``make_node`` builds until Ctrl-C, SIGTERM or shutdown; 0 on a clean exit,
    1 when the node could not start (its error is printed, not a traceback), or the node's
    ``exit_code`` when it ended itself on a failure. ``--help`` prints
    ``usage`` and exits. ``executor``: makes the executor to spin with (default rclpy's
    single-threaded one); nodes that must not lose 1 kHz data pass EventsExecutor.
    ``graceful_stop`` (with ``executor``): after the first SIGINT or SIGTERM spin on until
    ``node.ready_to_stop(seconds since it)`` is true or a second signal comes."""
    argv = list(args) if args is not None else sys.argv
    if usage and ("--help" in argv[1:] or "-h" in argv[1:]):
        print(usage)
        return 0
    if graceful_stop and executor is None:
        raise ValueError("graceful_stop needs an executor")
    # before rclpy.init: rclpy's handler chains to the one it finds
    interrupts = None if graceful_stop else _Interrupts()
    error = _init(argv, own_signals=graceful_stop)
    stops = _StopRequests() if graceful_stop and error is None else None
    if error is not None:
        print(f"{Path(argv[0]).name if argv else 'node'}: error: bad --ros-args: {error}",
              file=sys.stderr)
        return USAGE_ERROR
    node = None
    code = 0
    sys.unraisablehook = quiet_interrupts(sys.unraisablehook)
    try:
        node = make_node()
        if executor is None:
            rclpy.spin(node)
        else:
            # spin_once in a loop: rclpy 7's EventsExecutor.spin() busy-waits (a whole core)
            ex = executor()
            ex.add_node(node)
            while rclpy.utilities.ok() and not (stops is not None and stops.done(node)):
                try:
                    ex.spin_once(timeout_sec=0.1)
                except InvalidHandle:
                    # a callback on another of the executor's threads destroyed an entity
                    # (hub_driver's lifecycle cleanup after a lost bus destroys its
                    # publishers) while this thread put it in the wait set (rclpy issues 1284,
                    # 1355): the executor's next wait leaves it out. Raised, it ended the node
                    continue
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    except Exception:
        # Ctrl-C or SIGTERM took the context while the node was still being built (rcl then
        # refuses to create its timers, publishers, lifecycle state machine): a stop, not a
        # failure. The same Ctrl-C's KeyboardInterrupt may land while this is being told
        # (make test-repeat LOAD=2: the daq, inside rclpy.utilities.ok()): a stop as well
        try:
            if rclpy.utilities.ok() and not (interrupts is not None and interrupts.came):
                raise
        except KeyboardInterrupt:
            pass
    finally:
        # the clean-up (the servo left safe, the bag closed) runs to its end: a second Ctrl-C,
        # or the first one's KeyboardInterrupt arriving late, must not cut it short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
            # a node that ended itself on a failure (a full disk) says so in its status
            code = code or int(getattr(node, "exit_code", 0))
        _shut_down()
    return code


def _shut_down() -> None:
    """rclpy.utilities.try_shutdown, once more where rclpy's own SIGINT handler may shut the
    context down between try_shutdown's check and its call: rcl then says "rcl_shutdown already
    called", which is the state wanted (make test-repeat LOAD=2: the daq's Ctrl-C ended with a
    traceback and status 1)."""
    try:
        rclpy.utilities.try_shutdown()
    except RCLError as exc:
        if "already called" not in str(exc):
            raise


def parameter_usage(executable: str, doc: str | None, parameters: Sequence[Any]) -> str:
    """``--help`` text of a node: what it is and its parameters (name, default, meaning)."""
    lines = [f"usage: {executable} [--ros-args -p NAME:=VALUE ...]", "",
             (doc or "").strip().splitlines()[0], "", "parameters:"]
    for p in parameters:
        lines.append(f"  {p.name} (default {p.default!r}): {p.description}")
    return "\n".join(lines)


