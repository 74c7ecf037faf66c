"""How long one Python thread may keep the GIL while another waits for it, for the processes
with a timed thread (hub_driver's control loop, the twin's pacing, the emulated devices).

CPython hands the GIL to a waiting thread only after 5 ms by default: a control cycle or a
device's reply due in 1-4 ms would wait behind an executor's callback or a physics burst."""

from __future__ import annotations

import sys

__all__ = ["SWITCH_INTERVAL_S", "prompt_thread_switching"]

#: the longest a thread holds the GIL while another waits for it [s]
SWITCH_INTERVAL_S = 2e-4


def prompt_thread_switching() -> None:
    """Let a woken timed thread have the GIL within ``SWITCH_INTERVAL_S`` (process-wide)."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)
