"""A clockless stream's stamps (flm_sensors.stream_timing, through flm_sensors.daq_core) held
against the true sample times of a simulated laser: a pause, lost bytes, garbage and a replug
leave each stream's stamps monotonic and within the stated bound; a gap in the stream is a gap
in its stamps; each stream has its own stall; implausible values are NaN and counted."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from flm_sensors.backend import SampleBlock
from flm_sensors.backend_ild1402 import PlausibleSteps
from flm_sensors.daq_core import Acquisition
from flm_sensors.daq_settings import daq_settings
from flm_sensors.stream_timing import STATUS_IMPLAUSIBLE

P = 1e-3  # 1 kHz
BURST = 4  # samples per delivery, as USB delivers them


class Laser:
    """A laser whose sample k is taken at true time k * P; the host counts what it receives
    (its device time), receiving each burst 1-2 ms after its newest sample."""

    def __init__(self, name: str, seed: int = 0) -> None:
        self.name = name
        self.rng = random.Random(seed)
        self.k = 0  # samples taken
        self.count = 0  # samples the host has counted (its device time / P)
        self.restarted = True

    def burst(self, n: int = BURST, deliver: bool = True, extra: int = 0,
              drop: int = 0) -> tuple[SampleBlock | None, np.ndarray]:
        """The next ``n`` samples (their true times), delivered unless not; ``extra`` garbage
        samples decoded among them, ``drop`` of them lost on the way."""
        true = (self.k + np.arange(n)) * P
        self.k += n
        if not deliver:
            return None, true[:0]
        arrival = true[-1] + 1e-3 + 1e-3 * self.rng.random()
        kept = true[drop:]
        values = np.full(len(kept) + extra, 0.1)
        status = np.zeros(len(values), dtype=np.uint8)
        if extra:
            at = sorted(self.rng.sample(range(len(values)), extra))
            values[at] = math.nan
            status[at] = STATUS_IMPLAUSIBLE
            kept = np.insert(kept, [min(a, len(kept)) for a in at], np.nan)
        block = SampleBlock(self.name, self.count * P, P, arrival, {self.name: values}, None,
                            status, counted=True, restarted=self.restarted)
        self.count += len(values)
        self.restarted = False
        return block, kept

    def replug(self) -> None:
        self.count = 0
        self.restarted = True


def run(acq: Acquisition, laser: Laser, bursts: int, **kwargs: int | bool
        ) -> tuple[np.ndarray, np.ndarray]:
    """Stamps [s] and the true times of the samples they stamp (NaN for garbage)."""
    stamps, truth = [], []
    for _ in range(bursts):
        block, true = laser.burst(**kwargs)  # type: ignore[arg-type]
        if block is None:
            continue
        out = acq.process([block], block.host_time)
        s, _ = out.ranges[laser.name]
        keep = np.asarray(block.status == 0)
        got = s * 1e-9
        stamps.append(got)
        # a kept sample's truth: the garbage ones the timing took out are gone from both
        truth.append(true if len(got) == len(true) else true[keep[:len(true)]] if
                     len(got) == int(keep.sum()) else true[:len(got)])
    if not stamps:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(stamps), np.concatenate(truth)


@pytest.fixture
def acq() -> Acquisition:
    return Acquisition(daq_settings({"backend": "ild1402", "lag_s": 0.0}))


def settle(acq: Acquisition, laser: Laser, seconds: float = 3.0) -> None:
    run(acq, laser, int(seconds / (BURST * P)))


def errors(stamps: np.ndarray, truth: np.ndarray) -> np.ndarray:
    ok = np.isfinite(truth)
    return stamps[ok] - truth[ok]


def settled_offset(acq: Acquisition, laser: Laser) -> float:
    """Settle the mapping, then its constant latency (the median stamp error of 50 bursts)."""
    settle(acq, laser)
    return float(np.median(errors(*run(acq, laser, 50))))


def test_a_pause_is_a_gap_in_the_stamps_not_a_shift(acq):
    laser = Laser("tip")
    offset = settled_offset(acq, laser)
    before, _ = run(acq, laser, 1)
    run(acq, laser, 125, deliver=False)  # 0.5 s: the laser paused, nothing taken is sent
    stamps, truth = run(acq, laser, 250)
    assert stamps[0] - before[-1] == pytest.approx(0.5 + P, abs=0.004)  # the samples not sent
    assert np.all(np.abs(errors(stamps, truth) - offset) < 0.004)
    assert acq.timing["tip"].events.gaps == 1
    assert np.all(np.diff(stamps) > 0)


def test_lost_bytes_shift_the_stamps_for_at_most_a_bin(acq):
    laser = Laser("tip")
    offset = settled_offset(acq, laser)
    run(acq, laser, 1, drop=3)  # 3 samples lost on the way (6 bytes)
    stamps, truth = run(acq, laser, 500)  # 2 s
    err = errors(stamps, truth) - offset
    assert np.all(np.abs(err) < 0.0035)  # never worse than the samples lost (+ jitter)
    assert np.all(np.abs(err[-250:]) < 0.001)  # within a bin, back to the truth
    assert acq.timing["tip"].events.gap_samples == 3
    assert np.all(np.diff(stamps) > 0)


def test_garbage_decoded_as_samples_is_nan_and_taken_out_not_time(acq):
    laser = Laser("tip")
    offset = settled_offset(acq, laser)
    all_stamps = []
    for _ in range(10):  # bursts of garbage: 3 extra codes each time
        stamps, _ = run(acq, laser, 1, extra=3)
        all_stamps.append(stamps)
        more, more_truth = run(acq, laser, 25)
        all_stamps.append(more)
        assert np.all(np.abs(errors(more, more_truth) - offset) < 0.0035)
    stamps = np.concatenate(all_stamps)
    assert np.all(np.diff(stamps) > 0)
    assert acq.health.implausible_samples == 30
    assert acq.timing["tip"].events.excess_samples > 0


def test_a_replug_restarts_the_stream_and_the_other_goes_on(acq):
    tip, mid = Laser("tip", 1), Laser("mid", 2)
    for _ in range(750):
        for laser in (tip, mid):
            block, _ = laser.burst()
            acq.process([block], block.host_time)
    before = acq._monotonic["tip"].last_ns * 1e-9
    for _ in range(500):  # 2 s unplugged: mid goes on
        tip.burst(deliver=False)
        block, _ = mid.burst()
        acq.process([block], block.host_time)
        assert not acq.check_stall(block.host_time) or acq.health.stalled_sources == {"tip"}
    assert acq.health.stalled_sources == {"tip"}
    tip.replug()
    stamps, truth = run(acq, tip, 250)
    assert stamps[0] > before  # never back
    assert np.all(np.abs(errors(stamps, truth)[100:]) < 0.004)
    assert acq.timing["tip"].events.restarts == 1
    assert "tip" not in acq.health.stalled_sources


def test_stamps_never_step_back_from_the_first_one(acq):
    laser = Laser("mid", 7)
    stamps, _ = run(acq, laser, 25)  # the first 100 ms: the mapping still settles
    assert np.all(np.diff(stamps) > 0)


@pytest.mark.parametrize(("values", "flagged"), [
    ([0.10, 0.1005, 0.101, 0.20, 0.1015], [3]),  # one jump: garbage
    ([0.10, 0.13, 0.1301, 0.1302], [1]),  # a real change: two agreeing samples accept it
    ([0.10, math.nan, 0.1008, math.inf], []),  # REP-117 specials are not jumps
])
def test_a_jump_beyond_the_sensors_rate_is_nan(values, flagged):
    ranges, status = PlausibleSteps(0.002).filter(np.array(values))
    assert list(np.flatnonzero(status == STATUS_IMPLAUSIBLE)) == flagged
    assert all(math.isnan(ranges[i]) for i in flagged)
