"""The backends against emulated devices on pseudo-terminals, and the backend registry."""

from __future__ import annotations

import importlib.util
import itertools
import math
import time

import numpy as np
import pytest

from flm_sensors.backend import BackendError, BackendUnplugged, available_backends, create_backend
from flm_sensors.daq_emulator import DaqEmulator, Ild1402Emulator
from flm_sensors.daq_settings import daq_settings
from flm_sensors.ild1402 import Ild1402Range
from flm_sensors.scaling import AdcSpec, ChannelScaling
from flm_sensors.serial_port import DRAIN_S

SCALING, ADC = ChannelScaling(), AdcSpec()


def waveform(t: float) -> tuple[tuple[int, int], int]:
    tip = 0.1 + 0.03 * math.sin(2 * math.pi * 2.0 * t)
    mid = 0.1 - 0.01 * math.sin(2 * math.pi * 5.0 * t)
    return (SCALING.counts_for(tip, ADC), SCALING.counts_for(mid, ADC)), int(0.3 <= t < 0.6)


def collect(backend, seconds: float) -> list:
    blocks = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        blocks += backend.read(0.02)
    return blocks


def collect_samples(backend, count: int, timeout: float = 60.0) -> list:
    """Blocks until ``count`` samples came (a loaded host delivers them late, but delivers)."""
    blocks: list = []
    deadline = time.monotonic() + timeout
    while sum(len(b.channels["tip"]) for b in blocks) < count:
        assert time.monotonic() < deadline, f"fewer than {count} samples in {timeout} s"
        blocks += backend.read(0.02)
    return blocks


def serial_backend(path: str):
    return create_backend("serial", daq_settings({"serial.port": path}), time.time)


def test_the_serial_backend_gives_the_emulated_samples_exactly() -> None:
    with DaqEmulator(waveform) as emulator:
        backend = serial_backend(emulator.path)
        backend.open()
        try:
            blocks = collect(backend, 1.0)
        finally:
            backend.close()
    assert blocks
    tip = np.concatenate([b.channels["tip"] for b in blocks])
    digital = np.concatenate([b.digital for b in blocks])
    first = round(blocks[0].device_time * 1e6)  # the port opened after the stream began
    start = next(i for i, f in enumerate(emulator.log.frames)
                 if f.frame.device_time_us == first)
    sent = emulator.log.frames[start:start + len(tip)]
    expected = SCALING.ranges([f.frame.counts[0] for f in sent], ADC)
    assert np.array_equal(tip, expected)
    assert list(digital) == [f.frame.digital for f in sent]
    # one block per burst, each continuing the last on the device clock
    for a, b in itertools.pairwise(blocks):
        assert b.device_time == pytest.approx(a.last_device_time + 1e-3, abs=1e-9)
        assert b.lost_before == 0


@pytest.mark.parametrize("fault", ["garbage_bytes", "flip_bits", "truncate", "drop",
                                   "skip_sequence"])
def test_damage_is_dropped_and_counted_never_published(fault: str) -> None:
    with DaqEmulator(waveform) as emulator:
        backend = serial_backend(emulator.path)
        backend.open()
        try:
            collect(backend, 0.2)
            with emulator.lock:
                setattr(emulator.faults, fault, 50 if fault == "garbage_bytes" else 5)
            blocks = collect_samples(backend, 400)
            counters = backend.counters()
        finally:
            backend.close()
    intact = {f.frame.sequence: f.frame for f in emulator.log.frames if f.intact}
    seen = 0
    for block in blocks:
        for i, value in enumerate(block.channels["tip"]):
            # every value published is the scaled count of an intact frame at its own time
            t_us = round((block.device_time + i * block.period) * 1e6)
            frame = next(f for f in intact.values() if f.device_time_us == t_us)
            assert value == SCALING.ranges([frame.counts[0]], ADC)[0]
            seen += 1
    assert seen > 300
    if fault in ("flip_bits", "truncate"):
        assert counters["crc_errors"] + counters["skipped_bytes"] > 0
        assert counters["lost_frames"] == 5
    if fault in ("drop", "skip_sequence"):
        assert counters["lost_frames"] == 5
        assert sum(b.lost_before for b in blocks) == 5


def test_an_unplugged_daq_raises_unplugged() -> None:
    emulator = DaqEmulator(waveform)
    emulator.start()
    backend = serial_backend(emulator.path)
    backend.open()
    collect(backend, 0.1)
    emulator.unplug()
    with pytest.raises(BackendUnplugged):
        collect(backend, 0.5)
    backend.close()


def test_a_missing_port_is_a_clear_error() -> None:
    backend = serial_backend("/dev/does_not_exist")
    with pytest.raises(BackendUnplugged, match="cannot open serial DAQ at /dev/does_not_exist"):
        backend.open()


def test_the_ild1402_backend_reads_both_lasers_and_the_trigger_daq() -> None:
    rng = Ild1402Range()
    tip = Ild1402Emulator(lambda t: rng.code_of(0.1 + 0.02 * math.sin(6 * t)))
    errors = {0: 16370, 1: 16372, 2: 16374, 3: 16376}  # each error code for 0.1 s
    # after the backend has opened its three ports (each drained of stale data first)
    first = 3 * DRAIN_S + 0.3

    def mid_code(t: float) -> int:
        slot = int((t - first) / 0.1)
        return errors[slot] if first <= t < first + 0.4 else rng.code_of(0.09)

    mid = Ild1402Emulator(mid_code)
    trigger = DaqEmulator(lambda t: (waveform(t)[0], int(first <= t < first + 0.3)))
    with tip, mid, trigger:
        settings = daq_settings({"backend": "ild1402", "tip.port": tip.path,
                                 "mid.port": mid.path, "serial.port": trigger.path})
        backend = create_backend("ild1402", settings, time.time)
        backend.open()
        try:
            blocks = collect(backend, first + 0.6 - 3 * DRAIN_S)
        finally:
            backend.close()
    by_source: dict[str, list] = {}
    for b in blocks:
        by_source.setdefault(b.source, []).append(b)
    assert set(by_source) == {"tip", "mid", "trigger"}
    tips = np.concatenate([b.channels["tip"] for b in by_source["tip"]])
    sent = [rng.range_of(c) for _, c, _ in tip.sent]
    start = next(i for i in range(len(sent)) if np.allclose(sent[i:i + 20], tips[:20]))
    assert np.allclose(tips, sent[start:start + len(tips)])
    mids = np.concatenate([b.channels["mid"] for b in by_source["mid"]])
    # REP-117: no object and too far +inf, too close -inf, not evaluable NaN, 0.1 s each
    assert np.isneginf(mids).sum() == pytest.approx(100, abs=3)
    assert np.isposinf(mids).sum() == pytest.approx(200, abs=5)
    assert np.isnan(mids).sum() == pytest.approx(100, abs=3)
    assert np.allclose(mids[np.isfinite(mids)], rng.range_of(rng.code_of(0.09)))
    assert any(b.digital.any() for b in by_source["trigger"])
    assert all(not b.channels for b in by_source["trigger"])


def test_the_registry_has_every_backend_module() -> None:
    assert available_backends() == ["ild1402", "nidaqmx", "serial"]
    with pytest.raises(BackendError, match="unknown backend 'labjack'"):
        create_backend("labjack", None, time.time)


@pytest.mark.skipif(importlib.util.find_spec("nidaqmx") is not None,
                    reason="nidaqmx is installed")
def test_nidaqmx_without_nidaqmx_fails_at_open_saying_what_to_install() -> None:
    backend = create_backend("nidaqmx", daq_settings({"backend": "nidaqmx"}), time.time)
    with pytest.raises(BackendError, match="pip install nidaqmx"):
        backend.open()
