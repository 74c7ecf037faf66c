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
from flm_common.setpoint_stream import StreamRules

__all__ = ["HUB_INTERFACE", "move_limits", "stream_rules"]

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
    Param("stream.enabled", False, "hub/move and hub/trajectory moves are controlled: they take "
          "a vibration controller's setpoints on hub/setpoint_stream during the move and "
          "stream.tail_s after it (docs/control.md)", read_only=False),
    Param("stream.max_correction_deg", 10.0, "the largest correction of the move's angle a "
          "streamed setpoint may make [deg]; a setpoint beyond it is refused", 0.01, 45.0),
    Param("stream.missed_cycles", 2, "control cycles without a streamed setpoint after which "
          "a controlled move falls back to its own curve", 1, 50),
    Param("stream.tail_s", 1.5, "how long after the move's end a controlled move still takes "
          "setpoints [s]; then the correction is blended out", 0.0, 60.0),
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


def stream_rules(values: Mapping[str, Any], period_s: float, limits: MoveLimits) -> StreamRules:
    """The stream.* parameters (already checked) as the stream's rules at ``period_s``."""
    return StreamRules(period_s, limits, math.radians(float(values["stream.max_correction_deg"])),
                       int(values["stream.missed_cycles"]), float(values["stream.tail_s"]))
