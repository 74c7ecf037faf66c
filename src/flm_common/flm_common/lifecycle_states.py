"""The primary state a managed (lifecycle) node is in after each transition, by the outcome of
its callback: rcl_lifecycle's default state machine (design.ros2.org "Managed nodes"), kept
here so that flm's nodes know their state without reading rclpy's private attributes. No rclpy.
"""

from __future__ import annotations

from typing import Final, Literal

__all__ = ["LifecycleStates", "Outcome", "Transition"]

Transition = Literal["configure", "activate", "deactivate", "cleanup", "shutdown", "error"]
Outcome = Literal["success", "failure", "error"]

#: (transition, its callback's outcome) -> the primary state it ends in ("error" goes through
#: errorprocessing: see :meth:`LifecycleStates.after`)
_NEXT: Final[dict[tuple[str, str], str]] = {
    ("configure", "success"): "inactive", ("configure", "failure"): "unconfigured",
    ("activate", "success"): "active", ("activate", "failure"): "inactive",
    ("deactivate", "success"): "inactive", ("deactivate", "failure"): "active",
    ("cleanup", "success"): "unconfigured", ("cleanup", "failure"): "inactive",
    ("shutdown", "success"): "finalized", ("shutdown", "failure"): "finalized",
    ("error", "success"): "unconfigured", ("error", "failure"): "finalized",
    ("error", "error"): "finalized",
}


class LifecycleStates:
    """The label of the node's primary state (``unconfigured`` at birth)."""

    def __init__(self) -> None:
        self.label = "unconfigured"

    def after(self, transition: Transition, outcome: Outcome) -> str:
        """Record that ``transition``'s callback returned ``outcome``; the new label. An
        ``error`` outcome leaves the label for the error callback's own outcome to set."""
        if outcome == "error" and transition != "error":
            return self.label
        self.label = _NEXT[(transition, outcome)]
        return self.label
