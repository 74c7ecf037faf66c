"""The twin node's parameters: one table for the node's declarations (with descriptors), for
config/twin.yaml and for `flm simulate --bag`, and the mapping onto the twin's core. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from flm_common.assignments import assignments
from flm_common.hub_interface_parameters import HUB_INTERFACE, move_limits
from flm_common.parameter_table import Param, check_values
from flm_common.parameter_table import parameters_markdown as parameter_table_markdown
from flm_common.realtime import THREAD_PRIORITY
from flm_sim.physics.config import ConfigError, TwinConfig, preset
from flm_sim.physics.laser_model import LaserModel
from flm_sim.twin.core import TwinSettings

__all__ = ["BY_NAME", "PARAMETERS", "check", "parameters_markdown", "twin_config", "twin_settings"]

PARAMETERS: tuple[Param, ...] = (
    Param("preset", "nominal", "physical preset of the twin: nominal (Table 1, steel) or paper"),
    Param("cable_pairs", 1, "cable pairs: 0, 1 or 2", 0, 2),
    Param("payload_kg", 0.18, "tip payload [kg] (the paper: 0.18, 0.12, 0.06)", 0.0, 2.0),
    Param("segments", 20, "rigid segments of the link model", 2, 200),
    Param("overrides", [""], "more twin parameters as dotted KEY=VALUE, e.g. "
          "cables.pretension=2 (see docs/physics.md)"),
    Param("control_rate_hz", 250.0, "rate of joint_states and hub/reference [Hz]; divides the "
          "DAQ's 1 kHz", 1.0, 1000.0),
    Param("speed", 1.0, "1: paced to wall time, stamps from the ROS clock; 0: as fast as "
          "possible; other: that multiple of real time. Not 1: stamps are simulated time from "
          "0 and /clock is published", 0.0, 1000.0),
    Param("startup_delay_s", 0.0, "wall time to wait before simulated time starts (lets "
          "subscribers connect first)", 0.0, 60.0),
    Param("wait_for_subscribers_s", 0.0, "before that, wait up to this long until every topic "
          "of the twin has a subscriber (a recorder, say), so that it gets the run from t = 0 "
          "[s]", 0.0, 600.0),
    Param("autostart_move_at_s", -1.0, "simulated time at which to run the move of move.* by "
          "itself; negative: never", -1.0, 1e6),
    Param("stop_after_s", -1.0, "simulated time after which the node exits; negative: never",
          -1.0, 1e6),
    *HUB_INTERFACE,
    Param("trigger_delay_s", 0.0, "delay of each trigger edge after the first / last setpoint "
          "[s]", 0.0, 0.1),
    Param("laser.tip_x_m", 0.5, "where the tip laser's spot is along the link [m]", 0.0, 1.0),
    Param("laser.mid_x_m", 0.3, "where the mid-link laser's spot is along the link [m]", 0.0,
          1.0),
    Param("laser.standoff_m", 0.1, "laser to undeflected link [m] (ILD1402-100 mid-range)", 0.05,
          0.15),
    Param("laser.noise_m", 12e-6, "laser noise, one standard deviation [m]; 0 = off", 0.0, 1e-3),
    Param("laser.resolution_m", 0.0, "laser output resolution [m]; 0 = continuous", 0.0, 1e-3),
    Param("laser.update_rate_hz", 1500.0, "the laser's internal rate [Hz]; 0 = ideal", 0.0,
          1e5),
    Param("laser.lag_s", 0.002, "the laser's output lag [s]; 0 = off", 0.0, 0.05),
    Param("noise_seed", 0, "seed of the laser noise (same seed, same run)", 0, 2**31 - 1),
    THREAD_PRIORITY,  # the physics thread's, while paced (speed > 0)
)
BY_NAME = {p.name: p for p in PARAMETERS}


def check(values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults filled in, types and ranges checked; raises ConfigError naming the parameter."""
    return check_values(PARAMETERS, values, "twin node", ConfigError)


def twin_config(values: Mapping[str, Any]) -> TwinConfig:
    """The twin's configuration from its parameters."""
    v = check(values)
    overrides: dict[str, Any] = {"cables.pairs": int(v["cable_pairs"]),
                                 "payload.mass": float(v["payload_kg"]),
                                 "link.segments": int(v["segments"])}
    overrides.update(assignments((item for item in v["overrides"] if item), "overrides",
                                 ConfigError))
    return preset(str(v["preset"]), overrides)


def twin_settings(values: Mapping[str, Any], config: TwinConfig) -> TwinSettings:
    """The twin node's device settings from its parameters."""
    v = check(values)
    try:
        limits = move_limits(v)
        laser = LaserModel(standoff_m=float(v["laser.standoff_m"]),
                           update_rate_hz=float(v["laser.update_rate_hz"]),
                           lag_s=float(v["laser.lag_s"]), noise_m=float(v["laser.noise_m"]),
                           resolution_m=float(v["laser.resolution_m"]))
        for name in ("laser.tip_x_m", "laser.mid_x_m"):
            if not 0.0 < v[name] <= config.link.length:
                raise ValueError(f"{name} {v[name]} m is not on the link "
                                 f"(0, {config.link.length}] m")
        return TwinSettings(control_rate_hz=float(v["control_rate_hz"]),
                            trigger_delay_s=float(v["trigger_delay_s"]), limits=limits,
                            laser=laser, laser_x_m=(float(v["laser.tip_x_m"]),
                                                    float(v["laser.mid_x_m"])),
                            noise_seed=int(v["noise_seed"]),
                            stream_max_correction_rad=math.radians(
                                float(v["stream.max_correction_deg"])),
                            stream_tail_s=float(v["stream.tail_s"]),
                            stream_missed_cycles=int(v["stream.missed_cycles"]))
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


def parameters_markdown() -> str:
    """docs/twin.md's table of the twin node's parameters."""
    return parameter_table_markdown(PARAMETERS)
