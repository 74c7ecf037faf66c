"""The daq node's parameters (one table: declarations, config/daq.yaml, docs/daq.md) and the
typed settings the backends get. Pure."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from flm_common.parameter_table import Param, ParameterError, check_values
from flm_common.parameter_table import parameters_markdown as table_markdown
from flm_common.realtime import THREAD_PRIORITY
from flm_sensors.scaling import SIGNALS, AdcSpec, ChannelScaling

__all__ = ["DAQ", "DaqSettings", "daq_markdown", "daq_settings"]


def _channel_params(laser: str, adc_channel: int) -> tuple[Param, ...]:
    return (
        Param(f"{laser}.adc_channel", adc_channel, f"the {laser} laser's analog channel in the "
              "DAQ's frame (0-based)", 0, 7),
        Param(f"{laser}.signal", "current_4_20ma", f"the {laser} laser's analog output",
              choices=SIGNALS),
        Param(f"{laser}.shunt_ohm", 200.0, "shunt the 4-20 mA current flows through [ohm] "
              "(current_4_20ma)", 1.0, 1000.0),
        Param(f"{laser}.range_start_m", 0.05, "start of the sensor's measuring range [m]",
              0.0, 2.0),
        Param(f"{laser}.range_span_m", 0.1, "the sensor's measuring range [m]", 1e-3, 2.0),
        Param(f"{laser}.port", f"/dev/flm_laser_{laser}", f"ild1402 backend: the {laser} "
              "laser's RS422/USB port"),
    )


DAQ: tuple[Param, ...] = (
    Param("autostart", True, "configure and activate by itself at start"),
    Param("backend", "serial", "where the samples come from (flm_sensors/backend_*.py)",
          choices=("serial", "ild1402", "nidaqmx")),
    Param("rate_hz", 1000.0, "sample rate of the DAQ (and of the lasers' output) [Hz]", 1.0,
          20000.0),
    Param("serial.port", "/dev/flm_daq", "serial DAQ: its port (for ild1402: the trigger's DAQ; "
          "empty: none)"),
    Param("serial.baud", 921600, "serial DAQ: baud rate", 9600, 12000000),
    Param("serial.channels", 2, "serial DAQ: analog channels per frame", 1, 8),
    Param("adc.bits", 16, "ADC resolution [bits] (10 um at the laser needs ~16)", 8, 24),
    Param("adc.vref_v", 5.0, "ADC full-scale input [V]", 0.1, 20.0),
    *_channel_params("tip", 0),
    *_channel_params("mid", 1),
    Param("trigger_bit", 0, "digital input bit wired to the servo's trigger output", 0, 7),
    Param("ild1402.baud", 115200, "ild1402 backend: the lasers' RS422 baud rate", 9600, 921600),
    Param("ild1402.max_step_m", 0.002, "ild1402 backend: the largest change of a range from one "
          "sample to the next (2 mm at 1 kHz: 2 m/s); a larger jump is garbage, published as NaN "
          "and counted [m]", 1e-5, 1.0),
    Param("nidaqmx.device", "Dev1", "nidaqmx backend: the NI device"),
    Param("nidaqmx.trigger_line", "port0/line0", "nidaqmx backend: the trigger's digital line"),
    Param("lag_s", 0.002, "the lasers' output lag, subtracted from their stamps [s] (ILD1402: "
          "~4 cycles at 1.5 kHz)", 0.0, 0.1),
    Param("stall_s", 0.1, "no data for this long is a stall (diagnostics ERROR) [s]", 0.01, 10.0),
    Param("reconnect_period_s", 0.5, "how often to reopen a lost device [s]", 0.05, 60.0),
    THREAD_PRIORITY,  # the reader's
)


@dataclass(frozen=True)
class DaqSettings:
    """The daq's checked parameters, typed, as the backends take them."""

    backend: str
    rate_hz: float
    serial_port: str
    serial_baud: int
    serial_channels: int
    adc: AdcSpec
    scaling: dict[str, ChannelScaling]
    adc_channel: dict[str, int]
    laser_port: dict[str, str]
    trigger_bit: int
    ild_baud: int
    ni_device: str
    ni_trigger_line: str
    lag_s: float
    stall_s: float
    reconnect_period_s: float
    ild_max_step_m: float = 0.002
    #: SCHED_FIFO priority the reader thread asks for (0: none; flm_common.realtime)
    thread_priority: int = 0

    @property
    def period(self) -> float:
        """The sample period [s]."""
        return 1.0 / self.rate_hz


def daq_settings(values: Mapping[str, Any]) -> DaqSettings:
    """The daq's parameters checked and typed: ParameterError names a bad one."""
    v = check_values(DAQ, values, "daq")
    try:
        adc = AdcSpec(int(v["adc.bits"]), float(v["adc.vref_v"]))
        scaling = {laser: ChannelScaling(v[f"{laser}.signal"], float(v[f"{laser}.shunt_ohm"]),
                                         float(v[f"{laser}.range_start_m"]),
                                         float(v[f"{laser}.range_span_m"]))
                   for laser in ("tip", "mid")}
        for laser, s in scaling.items():
            try:
                s.check_adc(adc)
            except ValueError as exc:
                raise ValueError(f"{laser}: {exc}") from exc
        channels = {laser: int(v[f"{laser}.adc_channel"]) for laser in ("tip", "mid")}
        if v["backend"] == "serial":
            for laser, ch in channels.items():
                if ch >= int(v["serial.channels"]):
                    raise ValueError(f"{laser}.adc_channel {ch} is not among the frame's "
                                     f"{v['serial.channels']} channels")
            if channels["tip"] == channels["mid"]:
                raise ValueError("tip and mid are on the same ADC channel")
    except ValueError as exc:
        raise ParameterError(str(exc)) from exc
    if not math.isfinite(float(v["rate_hz"])):
        raise ParameterError("rate_hz must be finite")
    return DaqSettings(v["backend"], float(v["rate_hz"]), v["serial.port"],
                       int(v["serial.baud"]), int(v["serial.channels"]), adc, scaling, channels,
                       {laser: v[f"{laser}.port"] for laser in ("tip", "mid")},
                       int(v["trigger_bit"]), int(v["ild1402.baud"]), v["nidaqmx.device"],
                       v["nidaqmx.trigger_line"], float(v["lag_s"]), float(v["stall_s"]),
                       float(v["reconnect_period_s"]), float(v["ild1402.max_step_m"]),
                       int(v["thread_priority"]))


def daq_markdown() -> str:
    """The parameter table of docs/daq.md (generated)."""
    return table_markdown(DAQ)
