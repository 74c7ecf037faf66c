"""From ADC counts to a laser's range, per channel (ILD1402 analog output). Pure numpy.

The ILD1402's analog output is 4-20 mA over its measuring range, d = start + span (I - 4 mA) /
16 mA, or 1-5 V with the voltage cable (its 250 ohm load turns the same current into a voltage).
Either way the DAQ sees a voltage v across a known resistance R (the shunt, or the cable's 250
ohm), so I = v / R. The sensor signals every error (no target, out of range, laser off) with
3.75 mA: NaN (REP-117: invalid). A current clearly below 4 mA that is not the error level is
below the range (-inf), above 20 mA above it (+inf); near 0 mA the loop is open (NaN).
Source: ILD1402 operating manual (docs/sources.md, section 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flm_common.arrays import FloatArray

__all__ = ["ERROR_BAND_A", "ERROR_CURRENT_A", "OPEN_LOOP_A", "RANGE_TOLERANCE_A", "SIGNALS",
           "VOLTAGE_CABLE_LOAD_OHM", "AdcSpec", "ChannelScaling"]

ERROR_CURRENT_A = 3.75e-3
ERROR_BAND_A = 0.10e-3  # around the error level
OPEN_LOOP_A = 2.0e-3  # below this the loop is broken: no sensor at all
RANGE_TOLERANCE_A = 0.05e-3  # 4-20 mA is read as in range this far beyond its ends
SIGNALS = ("current_4_20ma", "voltage_1_5v")
VOLTAGE_CABLE_LOAD_OHM = 250.0


@dataclass(frozen=True)
class AdcSpec:
    """The ADC: its resolution and full-scale voltage."""

    bits: int = 16
    vref_v: float = 5.0  # full scale of a unipolar input

    def __post_init__(self) -> None:
        if not 8 <= self.bits <= 24:
            raise ValueError(f"ADC bits must be 8-24, got {self.bits}")
        if not (math.isfinite(self.vref_v) and self.vref_v > 0):
            raise ValueError(f"ADC reference must be > 0 V, got {self.vref_v}")

    @property
    def volts_per_count(self) -> float:
        """Volts per ADC count."""
        return self.vref_v / ((1 << self.bits) - 1)


@dataclass(frozen=True)
class ChannelScaling:
    """A laser's analog output to its range: the signal (4-20 mA or 1-5 V), the load, the measuring
    range."""

    signal: str = "current_4_20ma"
    shunt_ohm: float = 200.0  # for current_4_20ma: the shunt the current flows through
    range_start_m: float = 0.050  # ILD1402-100: 50 mm + 100 mm
    range_span_m: float = 0.100

    def __post_init__(self) -> None:
        if self.signal not in SIGNALS:
            raise ValueError(f"signal must be one of {SIGNALS}, got {self.signal!r}")
        for name in ("shunt_ohm", "range_start_m", "range_span_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value}")

    @property
    def load_ohm(self) -> float:
        """The resistance the signal is read across [ohm]."""
        return self.shunt_ohm if self.signal == "current_4_20ma" else VOLTAGE_CABLE_LOAD_OHM

    def check_adc(self, adc: AdcSpec) -> None:
        """20 mA across the load must fit the ADC's input range."""
        top = 20e-3 * self.load_ohm * 1.02
        if top > adc.vref_v:
            raise ValueError(f"20 mA across {self.load_ohm:g} ohm is {top:.2f} V, beyond the "
                             f"ADC's {adc.vref_v:g} V; use a smaller shunt")

    def current(self, counts: npt.ArrayLike, adc: AdcSpec) -> FloatArray:
        """The current [A] of ADC counts."""
        return np.asarray(counts, dtype=float) * adc.volts_per_count / self.load_ohm

    def ranges(self, counts: npt.ArrayLike, adc: AdcSpec) -> FloatArray:
        """Ranges [m] with REP-117's special values."""
        i = self.current(counts, adc)
        d = self.range_start_m + self.range_span_m * (np.clip(i, 4e-3, 20e-3) - 4e-3) / 16e-3
        d = np.where(i < 4e-3 - RANGE_TOLERANCE_A, -np.inf, d)
        d = np.where(i > 20e-3 + RANGE_TOLERANCE_A, np.inf, d)
        d = np.where(np.abs(i - ERROR_CURRENT_A) <= ERROR_BAND_A, np.nan, d)
        return np.where(i < OPEN_LOOP_A, np.nan, d)

    def counts_for(self, range_m: float, adc: AdcSpec) -> int:
        """The ADC count a range gives (for emulators and tests)."""
        current = 4e-3 + 16e-3 * (range_m - self.range_start_m) / self.range_span_m
        return self.counts_for_current(current, adc)

    def counts_for_reading(self, range_m: float, adc: AdcSpec) -> int:
        """The ADC count of a reading with REP-117's special values, which :meth:`ranges` turns
        back into the same reading: NaN is the sensor's error current, -inf / +inf a current
        below / above 4-20 mA (for emulators fed by the twin)."""
        if math.isnan(range_m):
            return self.counts_for_current(ERROR_CURRENT_A, adc)
        if range_m == -math.inf:
            return self.counts_for_current(4e-3 - RANGE_TOLERANCE_A - 0.05e-3, adc)
        if range_m == math.inf:
            return self.counts_for_current(20e-3 + RANGE_TOLERANCE_A + 0.1e-3, adc)
        return self.counts_for(range_m, adc)

    def counts_for_current(self, current_a: float, adc: AdcSpec) -> int:
        """The ADC counts of a current [A]."""
        return round(current_a * self.load_ohm / adc.volts_per_count)

    def resolution_m(self, adc: AdcSpec) -> float:
        """One ADC count in metres."""
        return adc.volts_per_count / self.load_ohm / 16e-3 * self.range_span_m
