"""ADC counts to ranges, the ILD1402's analog output, with REP-117 specials."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flm_sensors.scaling import AdcSpec, ChannelScaling

ADC = AdcSpec(16, 5.0)


@pytest.mark.parametrize(("current_ma", "expected_m"), [
    (4.0, 0.050), (12.0, 0.100), (20.0, 0.150), (8.0, 0.075),
    (3.75, math.nan), (3.70, math.nan), (1.0, math.nan), (0.0, math.nan),
    (3.2, -math.inf), (21.0, math.inf), (3.97, 0.050), (20.03, 0.150),
])
@pytest.mark.parametrize("scaling", [ChannelScaling(), ChannelScaling(shunt_ohm=100.0),
                                     ChannelScaling("voltage_1_5v")])
def test_currents_to_ranges(current_ma: float, expected_m: float,
                            scaling: ChannelScaling) -> None:
    adc = AdcSpec(16, 5.2) if scaling.signal == "voltage_1_5v" else ADC
    counts = scaling.counts_for_current(current_ma * 1e-3, adc)
    got = float(scaling.ranges([counts], adc)[0])
    if math.isnan(expected_m):
        assert math.isnan(got)
    elif math.isinf(expected_m):
        assert got == expected_m
    else:
        assert got == pytest.approx(expected_m, abs=scaling.resolution_m(adc))


def test_one_count_is_a_few_micrometres_with_16_bits_and_far_too_much_with_10() -> None:
    assert ChannelScaling().resolution_m(ADC) == pytest.approx(2.4e-6, rel=0.01)
    assert ChannelScaling().resolution_m(AdcSpec(10, 5.0)) > 100e-6


def test_ranges_round_trip_through_counts() -> None:
    s = ChannelScaling()
    ranges = np.linspace(0.05, 0.15, 101)
    counts = [s.counts_for(r, ADC) for r in ranges]
    assert np.allclose(s.ranges(counts, ADC), ranges, atol=s.resolution_m(ADC))


@pytest.mark.parametrize(("kwargs", "match"), [({"signal": "pwm"}, "signal"),
                                               ({"shunt_ohm": 0.0}, "shunt_ohm"),
                                               ({"range_span_m": -1.0}, "range_span_m")])
def test_bad_scalings_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ChannelScaling(**kwargs)


def test_a_shunt_too_large_for_the_adc_is_refused() -> None:
    with pytest.raises(ValueError, match="smaller shunt"):
        ChannelScaling(shunt_ohm=250.0).check_adc(ADC)


@pytest.mark.parametrize("reading", [math.nan, -math.inf, math.inf, 0.05, 0.1234, 0.15])
@pytest.mark.parametrize("scaling", [ChannelScaling(), ChannelScaling("voltage_1_5v")])
def test_readings_with_special_values_round_trip(reading: float,
                                                 scaling: ChannelScaling) -> None:
    adc = AdcSpec(16, 5.2) if scaling.signal == "voltage_1_5v" else ADC
    got = float(scaling.ranges([scaling.counts_for_reading(reading, adc)], adc)[0])
    if math.isnan(reading):
        assert math.isnan(got)
    elif math.isinf(reading):
        assert got == reading
    else:
        assert got == pytest.approx(reading, abs=scaling.resolution_m(adc))
