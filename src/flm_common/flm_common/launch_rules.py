"""What a node's end means for a launch of flm's (flm_bringup's rig.launch.py and
twin.launch.py, flm_sim's twin.launch.py, and `flm bringup`'s supervisor): every node is
required, so one that ends stops the others, and one that ends non-zero makes the launch exit
1. :func:`exit_outcome` is the rule (pure); :func:`required` is its launch exit handler.

launch gives a non-zero exit status only for an exception raised in an action
(ros2/launch#780: a Shutdown, even after a crash, leaves `ros2 launch` at 0), so the handler
raises for a non-zero end; a node that ends cleanly by itself (the twin's stop_after_s) shuts
the launch down with status 0."""

from __future__ import annotations

import signal
from typing import Any

__all__ = ["STOPPED_STATUSES", "RequiredNodeEnded", "exit_outcome", "required"]

#: exit statuses of a node stopped by a signal it was sent: 0 (flm's nodes on Ctrl-C), and
#: SIGINT's and SIGTERM's negative statuses (a process that let the signal end it)
STOPPED_STATUSES = (0, -signal.SIGINT, -signal.SIGTERM)


class RequiredNodeEnded(RuntimeError):
    """A required node ended non-zero: launch logs this one line and exits with status 1."""


def exit_outcome(executable: str, returncode: int, stopping: bool) -> tuple[int, str]:
    """(the launch's exit status, what to say) when ``executable`` ended with ``returncode``;
    ``stopping``: the launch was already stopping (Ctrl-C, another node's end). Ending
    non-zero by itself (a bad parameter file, a crash, kill -9) is 1; ending cleanly is 0;
    while stopping, anything but a clean stop is 1 (it did not stop as asked)."""
    if stopping:
        if returncode in STOPPED_STATUSES:
            return 0, ""
        return 1, f"{executable} ended with exit status {returncode} while stopping"
    if returncode == 0:
        return 0, f"{executable} ended; stopping the others"
    return 1, f"{executable} ended with exit status {returncode}; stopping the others"


def required(executable: str) -> Any:
    """A launch_ros Node's ``on_exit`` action applying :func:`exit_outcome` (lab PC)."""
    from launch.actions import EmitEvent, LogInfo, OpaqueFunction
    from launch.events import Shutdown

    def on_exit(context: Any) -> list[Any] | None:
        event = context.locals.event  # launch.events.process.ProcessExited
        status, text = exit_outcome(executable, int(event.returncode), context.is_shutdown)
        if status:
            raise RequiredNodeEnded(text)
        if context.is_shutdown:
            return None
        return [LogInfo(msg=text), EmitEvent(event=Shutdown(reason=text))]

    return OpaqueFunction(function=on_exit)
