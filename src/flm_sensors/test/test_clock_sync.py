"""Device clock to host clock: a fast device clock and USB jitter give stamps without drift or
steps."""

from __future__ import annotations

import numpy as np
import pytest

from flm_sensors.clock_sync import ClockSync


def simulate(ppm: float, seconds: float, seed: int, latency: float = 0.4e-3,
             jitter_mean: float = 1.0e-3, period: float = 1e-3, block: int = 8):
    """Blocks of ``block`` samples; returns true times, mapped stamps and the sync."""
    rng = np.random.default_rng(seed)
    sync = ClockSync()
    n = int(seconds / period)
    true = np.arange(n) * period + 1000.0  # host epoch
    device = (true - 1000.0) * (1 + ppm * 1e-6) + 5.0  # the device's own counter
    stamps = np.empty(n)
    for start in range(0, n, block):
        end = min(n, start + block)
        delay = latency + rng.exponential(jitter_mean)
        if rng.random() < 0.01:
            delay += rng.uniform(5e-3, 30e-3)  # a USB hiccup
        sync.observe(device[end - 1], true[end - 1] + delay)
        stamps[start:end] = sync.map(device[start:end])
    return true, stamps, sync


@pytest.mark.parametrize(("ppm", "seed"), [(100.0, 0), (-100.0, 1), (0.0, 2), (250.0, 3)])
def test_stamps_follow_the_true_clock_without_drift_or_steps(ppm: float, seed: int) -> None:
    true, stamps, sync = simulate(ppm, 600.0, seed)
    settled = true >= true[0] + 30.0
    error = stamps[settled] - true[settled]
    # the fixed delivery latency (0.4 ms) stays in; the jitter and the drift do not
    assert np.abs(error - 0.4e-3).max() < 0.3e-3
    # no drift: the error at the end is the error after settling
    assert abs(error[-10000:].mean() - error[:10000].mean()) < 0.1e-3
    steps = np.diff(stamps[true >= true[0] + 2.0])
    device_period = 1e-3 * (1 + ppm * 1e-6)
    assert np.abs(steps - 1e-3).max() < 1e-6 + abs(device_period - 1e-3) + 1e-3 * 600e-6
    assert sync.estimate.drift_ppm == pytest.approx(-ppm, abs=5.0)


def test_mapping_before_any_observation_is_an_error() -> None:
    with pytest.raises(ValueError, match="no observation"):
        ClockSync().map(1.0)


def test_stale_data_at_start_does_not_leave_the_stamps_late() -> None:
    # a device buffered 1.5 s while nobody read its port; opened, the host gets that backlog
    # as fast as the link allows (here in 0.3 s), then live data
    sync = ClockSync()
    period, block, latency = 1e-3, 8, 0.4e-3
    backlog = 1500
    stamps, truth = [], []
    for start in range(0, 6000, block):
        last = start + block - 1
        device = 5.0 + last * period
        taken = 1000.0 + last * period
        if last < backlog:
            host = 1000.0 + backlog * period + 0.3 * last / backlog  # the backlog, delivered
        else:
            host = taken + latency
        sync.observe(device, host)
        stamps.append(sync.map(device))
        truth.append(taken)
    error = np.array(stamps) - np.array(truth)
    # once the backlog is through, the stamps are the live data's (the fixed latency in)
    after = np.arange(len(error)) * block >= backlog + 500
    assert np.abs(error[after] - latency).max() < 0.1e-3
    assert sync.restarts >= 1


def test_a_loaded_start_does_not_bend_the_stamps() -> None:
    """A host loaded in the first seconds delivers every block of a second late, so those
    seconds' minima rise (here by 2, 4, 6 ms): a line through the first three or four minima
    then says the device clock runs 0.2 % slow. A crystal is within 100 ppm: the fitted drift
    is bounded (``max_drift``), and the stamps stay one device period apart within 1 us, as
    the daq's stamp test holds them (tests/test_daq.py), while the load lasts and after."""
    sync = ClockSync()
    period, block, latency = 1e-3, 8, 0.4e-3
    rng = np.random.default_rng(7)
    stamps = []
    for start in range(0, 20_000, block):
        last = start + block - 1
        taken = 1000.0 + last * period
        second = int(last * period)
        load = {1: 2e-3, 2: 4e-3, 3: 6e-3}.get(second, 0.0)
        sync.observe(5.0 + last * period, taken + latency + load + rng.exponential(0.3e-3))
        stamps.extend(sync.map(5.0 + np.arange(start, last + 1) * period))
    steps = np.diff(np.array(stamps)[2000:])
    assert np.abs(steps - period).max() <= 1e-6
    assert abs(sync.estimate.drift_ppm) <= sync.max_drift * 1e6


def test_a_loaded_hosts_real_arrivals_give_the_true_drift_from_the_first_estimate() -> None:
    """Against a loaded host's real arrival pattern (data/daq_arrivals_loaded.npz, made by
    data/capture_daq_arrivals.py: the emulated DAQ at SCHED_FIFO with its clock 100 ppm fast,
    the real serial backend beside two CPU-bound processes per core; latency above its floor
    p50 2 ms, p99 4.3 ms, max 7.2 ms): the first estimate (three seconds of minima) is within
    15 ppm of the true -100 ppm and the last within 2 ppm; from the fourth second on, the
    stamps' spacing is the device's within 1 us per 1 ms sample and never steps."""
    from pathlib import Path

    data = np.load(Path(__file__).with_name("data") / "daq_arrivals_loaded.npz")
    device, host = data["device_s"], data["host_s"]
    true_ppm = -float(data["clock_ppm"])  # host - device shrinks as the device runs fast
    sync = ClockSync()
    estimates, stamps = [], []
    for d, h in zip(device, host, strict=True):
        sync.observe(float(d), float(h))
        stamps.append(float(sync.map(float(d))))
        if sync.estimate.bins >= 3 and (not estimates or
                                        estimates[-1][0] != sync.estimate.bins):
            estimates.append((sync.estimate.bins, sync.estimate.drift_ppm))
    assert estimates[0][0] == 3 and abs(estimates[0][1] - true_ppm) <= 15.0
    assert abs(estimates[-1][1] - true_ppm) <= 2.0 and estimates[-1][0] >= 25
    settled = (device - device[0]) >= 3.0
    host_per_device = np.diff(np.array(stamps)[settled]) / np.diff(device[settled])
    assert np.abs(host_per_device - (1 + true_ppm * 1e-6)).max() <= 1e-3  # 1 us per 1 ms
    assert sync.restarts == 0
