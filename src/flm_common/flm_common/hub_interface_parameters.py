"""Parameters of the hub interface that hub_driver and the twin share: the move of hub/move (and
its shaper), the move limits and the command rate limit, so both declare and validate alike.
Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from flm_common.input_shaper import SHAPERS
from flm_common.move_validation import MoveLimits
from flm_common.parameter_table import Param

__all__ = ["HUB_INTERFACE", "move_limits"]

HUB_INTERFACE: tuple[Param, ...] = (
    Param("move.target_deg", 45.0, "target angle of hub/move [deg]", -180.0, 180.0, False),
    Param("move.duration_s", 1.0, "duration of hub/move's 3-4-5 curve [s]", 0.0, 60.0, False),
    Param("move.shaper", "none", "input shaper of hub/move's curve: none, zv, zvd or ei (it "
          "adds half a period or one of each mode it cancels)", read_only=False,
          choices=SHAPERS),
    Param("move.shaper_hz", 0.0, "the mode the shaper cancels [Hz]; 0: on the twin, the modes "
          "that carry its own residual at the tip (flm shape's design; hub_driver has no "
          "model: give it)", 0.0, 1000.0, False),
    Param("move.shaper_zeta", 0.0, "that mode's damping ratio (with move.shaper_hz > 0)", 0.0,
          0.99, False),
    Param("move.shaper_more_hz", (), "further modes the shaper also cancels [Hz], convolved "
          "(flm shape prints the design's)", 0.0, 1000.0, False),
    Param("move.shaper_more_zeta", (), "their damping ratios, one per mode of "
          "move.shaper_more_hz (empty: 0 for each)", 0.0, 0.99, False),
    Param("limits.min_deg", -90.0, "lowest hub angle a move may target [deg]", -180.0, 180.0),
    Param("limits.max_deg", 90.0, "highest hub angle a move may target [deg]", -180.0, 180.0),
    Param("limits.max_velocity_rad_s", 2.0, "largest hub rate a move may reach [rad/s]", 1e-3,
          100.0),
    Param("limits.max_acceleration_rad_s2", 10.0, "largest hub acceleration a move may reach "
          "[rad/s^2]", 1e-3, 1000.0),
    Param("commands.min_interval_s", 0.2, "a command (hub/move or hub/trajectory; hub/enable; "
          "hub/reboot) sooner than this after the last of its kind is refused [s]; hub/stop "
          "never is", 0.0, 60.0),
)

def move_limits(values: Mapping[str, Any]) -> MoveLimits:
    """The limits.* parameters (already checked) as MoveLimits; ValueError if inconsistent."""
    return MoveLimits(math.radians(values["limits.min_deg"]),
                      math.radians(values["limits.max_deg"]),
                      float(values["limits.max_velocity_rad_s"]),
                      float(values["limits.max_acceleration_rad_s2"]))
