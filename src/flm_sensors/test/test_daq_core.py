"""Blocks to stamped ranges and trigger edges; stall detection."""

from __future__ import annotations

import numpy as np
import pytest

from flm_sensors.backend import SampleBlock
from flm_sensors.daq_core import Acquisition
from flm_sensors.daq_settings import daq_settings


def block(k0: int, n: int, levels: list[int] | None = None, lost: int = 0) -> SampleBlock:
    ranges = 0.1 + 1e-4 * np.arange(k0, k0 + n)
    digital = np.array(levels if levels is not None else [0] * n, dtype=np.uint8)
    return SampleBlock("daq", 10.0 + k0 * 1e-3, 1e-3, 1000.0 + (k0 + n - 1) * 1e-3 + 5e-4,
                       {"tip": ranges, "mid": ranges.copy()}, digital, np.zeros(n, np.uint8), lost)


@pytest.mark.parametrize("lag", [0.0, 0.002])
def test_stamps_are_device_times_on_the_host_clock_minus_the_lag(lag: float) -> None:
    acq = Acquisition(daq_settings({"lag_s": lag}))
    out = acq.process([block(0, 8)], 0.0)
    stamps, ranges = out.ranges["tip"]
    assert np.all(np.diff(stamps) == 1_000_000)
    # the first block fixes the offset: its last sample arrived 0.5 ms after it was taken
    assert stamps[-1] == round((1000.0 + 7e-3 + 5e-4 - lag) * 1e9)
    assert np.array_equal(ranges, 0.1 + 1e-4 * np.arange(8))


def test_edges_land_between_the_last_sample_at_the_old_level_and_the_first_at_the_new(
) -> None:
    acq = Acquisition(daq_settings({"lag_s": 0.002}))
    a = acq.process([block(0, 5, [0, 0, 0, 1, 1])], 0.0)
    b = acq.process([block(5, 5, [1, 1, 1, 1, 1])], 0.005)
    c = acq.process([block(10, 5, [0, 0, 0, 0, 0])], 0.010)  # the fall across two blocks
    tip_a = a.ranges["tip"][0]
    # the trigger is sampled directly: no laser lag in its stamp; half a sample (0.5 ms)
    # before the first sample at the new level
    assert a.edges == [(tip_a[3] + 2_000_000 - 500_000, True)]
    assert b.edges == []
    assert c.edges == [(c.ranges["tip"][0][0] + 2_000_000 - 500_000, False)]
    assert acq.health.edges == 2


def test_lost_samples_and_laser_errors_are_counted() -> None:
    acq = Acquisition(daq_settings({}))
    b = block(0, 4, lost=3)
    b.channels["tip"][1] = np.nan
    b.channels["tip"][2] = np.inf
    acq.process([b], 0.0)
    assert acq.health.lost_samples == 3
    assert acq.health.laser_errors["tip"] == 2 and acq.health.laser_errors["mid"] == 0


def test_a_stall_is_reported_once_when_it_begins_and_clears_with_data() -> None:
    acq = Acquisition(daq_settings({"stall_s": 0.1}))
    acq.process([block(0, 4)], 1.0)
    assert not acq.check_stall(1.05)
    assert acq.check_stall(1.11)
    assert not acq.check_stall(1.2)  # once
    assert acq.health.stalled and acq.health.stalls == 1
    acq.process([block(4, 4)], 1.3)
    assert not acq.health.stalled
