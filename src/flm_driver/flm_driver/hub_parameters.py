"""Parameters of the hub interface: those hub_driver and the twin share (the move of hub/move and
the move limits, so both validate alike), and hub_driver's own. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from flm_driver.control_table import MODELS
from flm_driver.input_shaper import SHAPERS
from flm_driver.move_validation import MoveLimits
from flm_driver.parameter_table import Param, ParameterError, check_values
from flm_driver.parameter_table import parameters_markdown as table_markdown

HUB_INTERFACE: tuple[Param, ...] = (
    Param("move.target_deg", 45.0, "target angle of hub/move [deg]", -180.0, 180.0, False),
    Param("move.duration_s", 1.0, "duration of hub/move's 3-4-5 curve [s]", 0.0, 60.0, False),
    Param("move.shaper", "none", "input shaper of hub/move's curve, for the first mode: none, "
          "zv, zvd or ei (it adds half a period or one)", read_only=False, choices=SHAPERS),
    Param("move.shaper_hz", 0.0, "the mode the shaper cancels [Hz]; 0: the twin's first mode "
          "of its own configuration (hub_driver has no model: give it)", 0.0, 1000.0, False),
    Param("move.shaper_zeta", 0.0, "that mode's damping ratio (with move.shaper_hz > 0)", 0.0,
          0.99, False),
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

HUB_DRIVER: tuple[Param, ...] = (
    Param("autostart", True, "configure and activate by itself at start (else wait for "
          "lifecycle transitions)"),
    Param("port", "/dev/flm_servo", "serial port of the RS485 adapter (the udev rule's symlink)"),
    Param("baud", 1000000, "bus baud rate: 57600, 115200, 1000000, 2000000, 3000000 or 4000000",
          57600, 4000000),
    Param("servo_id", 1, "the servo's DYNAMIXEL id", 0, 252),
    Param("model", "auto", "control-table layout; auto: from the Model Number",
          choices=("auto", *sorted(MODELS))),
    Param("control_rate_hz", 250.0, "rate of the setpoints, joint_states and hub/reference [Hz]",
          1.0, 1000.0),
    *HUB_INTERFACE,
    Param("trigger_port", 1, "external port (1-4) wired to the DAQ's trigger input", 1, 4),
    Param("zero_deg", 0.0, "the servo angle that is the hub's zero [deg]: hub angle = servo "
          "angle - zero_deg", -180.0, 180.0),
    Param("torque_off_on_exit", True, "torque off on deactivate, shutdown and Ctrl-C"),
    Param("max_consecutive_failures", 3, "control cycles in a row without a reply that abort "
          "a move", 1, 100),
    Param("latency_timer_ms", -1, "the USB adapter's latency timer the SDK's timeouts assume "
          "[ms]; -1: read it from sysfs (1 when there is none)", -1, 255),
)


def move_limits(values: Mapping[str, Any]) -> MoveLimits:
    """The limits.* parameters (already checked) as MoveLimits; ValueError if inconsistent."""
    return MoveLimits(math.radians(values["limits.min_deg"]),
                      math.radians(values["limits.max_deg"]),
                      float(values["limits.max_velocity_rad_s"]),
                      float(values["limits.max_acceleration_rad_s2"]))


def check_hub_driver(values: Mapping[str, Any]) -> dict[str, Any]:
    v = check_values(HUB_DRIVER, values, "hub_driver")
    try:
        move_limits(v)
    except ValueError as exc:
        raise ParameterError(f"limits.*: {exc}") from exc
    return v


def hub_driver_markdown() -> str:
    return table_markdown(HUB_DRIVER)
