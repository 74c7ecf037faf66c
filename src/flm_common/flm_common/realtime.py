"""Real-time scheduling for a node's timed thread, asked for by parameter as ros2_control's
controller_manager asks for its loop (its ``thread_priority``): SCHED_FIFO at that priority
where the process is permitted (root, CAP_SYS_NICE, or an ``rtprio`` limit in
/etc/security/limits.conf: docs/realtime.md), the default scheduler and a warning that says
how to be given the right where it is not. hub_driver's control loop, the daq's reader and
the recorder's spin ask with it, and each says what it got in its log and on /diagnostics.

Linux schedules threads, not processes: ``sched_setscheduler(0, ...)`` sets the calling
thread's policy, so the timed thread asks for itself as it starts. A SCHED_FIFO thread runs
before every SCHED_OTHER thread of the machine (a compile, a viewer, ``flm sweep``) whenever it
is runnable; all three threads sleep or block between their cycles, so they cannot starve it.
No rclpy."""

from __future__ import annotations

import os
from dataclasses import dataclass

from flm_common.parameter_table import Param

__all__ = ["EMULATOR_PRIORITY_ENV", "MAX_PRIORITY", "THREAD_PRIORITY", "Scheduling",
           "ask_for_fifo", "emulator_priority"]

#: SCHED_FIFO's highest priority on Linux (sched_get_priority_max)
MAX_PRIORITY = 99
#: the parameter each real-time node declares (ros2_control's name and range; 0: not asked)
THREAD_PRIORITY = Param(
    "thread_priority", 0, "SCHED_FIFO priority of the node's real-time thread, 1-99 (as "
    "ros2_control's thread_priority; 50 on a lab PC given rtprio, docs/realtime.md); 0: the "
    "default scheduler", 0, MAX_PRIORITY)


#: the environment variable that puts the emulated devices' threads (the servo's and the DAQ's
#: on their pseudo-terminals, in tests and ``flm emulate``) at SCHED_FIFO: in a load test the
#: hardware is not what the PC's load starves (make test sets it to 60)
EMULATOR_PRIORITY_ENV = "FLM_EMULATOR_PRIORITY"


def emulator_priority() -> int:
    """The SCHED_FIFO priority the emulated devices' threads ask for (0: none), from
    :data:`EMULATOR_PRIORITY_ENV` (ValueError naming it when it is not 0-99)."""
    text = os.environ.get(EMULATOR_PRIORITY_ENV, "0").strip() or "0"
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_PRIORITY:
        raise ValueError(f"{EMULATOR_PRIORITY_ENV} must be 0-{MAX_PRIORITY}, got {text!r}")
    return value


@dataclass(frozen=True)
class Scheduling:
    """What a thread asked for and what it runs with."""

    asked: int  # the SCHED_FIFO priority asked for; 0: none
    policy: str  # "SCHED_FIFO" or "SCHED_OTHER"
    priority: int  # its static priority (0 under SCHED_OTHER)
    refusal: str = ""  # why FIFO was not granted, when asked

    @property
    def granted(self) -> bool:
        """Asked for and running at SCHED_FIFO (or not asked)."""
        return not self.asked or self.policy == "SCHED_FIFO"

    def text(self) -> str:
        """One line for the log and /diagnostics."""
        if not self.asked:
            return f"{self.policy} (thread_priority 0: real-time scheduling not asked for)"
        if self.granted:
            return f"{self.policy} priority {self.priority}"
        return (f"{self.policy}: SCHED_FIFO priority {self.asked} refused ({self.refusal}); "
                "give the user an rtprio limit (docs/realtime.md) or run with thread_priority "
                "0")


def _current() -> tuple[str, int]:
    policy = os.sched_getscheduler(0)
    name = "SCHED_FIFO" if policy == os.SCHED_FIFO else \
        "SCHED_RR" if policy == os.SCHED_RR else "SCHED_OTHER"
    return name, os.sched_getparam(0).sched_priority


def ask_for_fifo(priority: int) -> Scheduling:
    """The calling thread at SCHED_FIFO ``priority`` (1-99) where permitted; 0 asks nothing.
    Never raises for a refusal: the refusal is in the result."""
    if not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(f"thread_priority must be 0-{MAX_PRIORITY}, got {priority}")
    if priority == 0:
        return Scheduling(0, *_current())
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:  # EPERM without the right
        return Scheduling(priority, *_current(), refusal=exc.strerror or str(exc))
    return Scheduling(priority, *_current())
