"""hub_driver's parameters: the hub interface's (flm_common.hub_interface_parameters, shared
with the twin) and its own. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from flm_common.hub_interface_parameters import HUB_INTERFACE, move_limits, stream_rules
from flm_common.move_validation import MoveLimits
from flm_common.parameter_table import Param, ParameterError, check_values
from flm_common.parameter_table import parameters_markdown as table_markdown
from flm_common.realtime import THREAD_PRIORITY
from flm_common.setpoint_stream import StreamRules
from flm_driver.control_table import MODELS

__all__ = ["HUB_DRIVER", "HubDriverSettings", "check_hub_driver", "hub_driver_markdown",
           "hub_driver_settings"]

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
    THREAD_PRIORITY,  # the control loop's
    *HUB_INTERFACE,
    Param("trigger_port", 1, "external port (1-4) wired to the DAQ's trigger input", 1, 4),
    Param("zero_deg", 0.0, "the servo angle that is the hub's zero [deg]: hub angle = servo "
          "angle - zero_deg", -180.0, 180.0),
    Param("torque_off_on_exit", True, "torque off on deactivate, shutdown and Ctrl-C"),
    Param("max_consecutive_failures", 3, "control cycles in a row without a reply that abort "
          "a move (with min_silence_s)", 1, 100),
    Param("min_silence_s", 0.05, "and for at least this long [s]: a busy PC misses a few "
          "replies in a row, a lost servo stays silent", 0.0, 5.0),
    Param("latency_timer_ms", -1, "the USB adapter's latency timer the SDK's timeouts assume "
          "[ms]; -1: read it from sysfs (1 when there is none)", -1, 255),
)


def check_hub_driver(values: Mapping[str, Any]) -> dict[str, Any]:
    """hub_driver's parameters checked against :data:`HUB_DRIVER` (ranges, choices, types)
    and the limits against each other: the checked values by name, or ParameterError."""
    v = check_values(HUB_DRIVER, values, "hub_driver")
    try:
        move_limits(v)
    except ValueError as exc:
        raise ParameterError(f"limits.*: {exc}") from exc
    return v


@dataclass(frozen=True)
class HubDriverSettings:
    """hub_driver's checked parameters, typed and in SI units (angles in rad), as the
    supervisor, the bus and the loop take them."""

    autostart: bool
    port: str
    baud: int
    servo_id: int
    model: str  # "auto" or a control-table layout of flm_driver.control_table.MODELS
    trigger_port: int
    latency_timer_ms: int  # -1: read it from sysfs
    control_rate_hz: float
    thread_priority: int
    zero: float  # the servo angle that is the hub's zero [rad]
    torque_off_on_exit: bool
    max_consecutive_failures: int
    min_silence_s: float
    limits: MoveLimits
    commands_min_interval_s: float
    #: the controlled moves' stream rules (the loop sets its own period and limits in them)
    stream: StreamRules


def hub_driver_settings(values: Mapping[str, Any]) -> HubDriverSettings:
    """:func:`check_hub_driver`, then typed: ParameterError names a bad parameter."""
    v = check_hub_driver(values)
    return HubDriverSettings(
        autostart=bool(v["autostart"]), port=str(v["port"]), baud=int(v["baud"]),
        servo_id=int(v["servo_id"]), model=str(v["model"]), trigger_port=int(v["trigger_port"]),
        latency_timer_ms=int(v["latency_timer_ms"]),
        control_rate_hz=float(v["control_rate_hz"]), thread_priority=int(v["thread_priority"]),
        zero=math.radians(float(v["zero_deg"])), torque_off_on_exit=bool(v["torque_off_on_exit"]),
        max_consecutive_failures=int(v["max_consecutive_failures"]),
        min_silence_s=float(v["min_silence_s"]), limits=move_limits(v),
        commands_min_interval_s=float(v["commands.min_interval_s"]),
        stream=stream_rules(v, 1.0 / float(v["control_rate_hz"]), move_limits(v)))


def hub_driver_markdown() -> str:
    """The parameter table of docs/hub_driver.md (generated)."""
    return table_markdown(HUB_DRIVER)
