"""daq through the real node against an emulated serial DAQ on a pseudo-terminal, seen by an
EventsExecutor subscriber: values, stamps, trigger edges, damaged streams, stalls, an unplugged
device, a missing driver, and Ctrl-C across processes."""

import math
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Range, TimeReference

from flm_common import contract
from flm_common.clock import SimulatedClock
from flm_sensors.daq_emulator import DaqEmulator
from flm_sensors.daq_node import DaqNode
from flm_sensors.scaling import AdcSpec, ChannelScaling

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from in_process import InProcessNode
from ros_listener import Listener

#: the daq's stamps, held to 1 us per sample against the host's clock: make test runs
#: this file alone, after the rest (a loaded host's scheduling is not the stamping's to measure)
pytestmark = pytest.mark.alone

TOPICS = [(contract.TOPIC_LASER_TIP, Range), (contract.TOPIC_LASER_MID, Range),
          (contract.TOPIC_TRIGGER, TimeReference), (contract.TOPIC_DIAGNOSTICS, DiagnosticArray)]
SCALING, ADC = ChannelScaling(), AdcSpec()
TRIGGER_PERIOD_S = 1.5


def waveform(t):
    tip = 0.1 + 0.03 * math.sin(2 * math.pi * 2.0 * t)
    mid = 0.1 - 0.01 * math.sin(2 * math.pi * 5.0 * t)
    high = (t % TRIGGER_PERIOD_S) >= 0.5
    return (SCALING.counts_for(tip, ADC), SCALING.counts_for(mid, ADC)), int(high)


@pytest.fixture
def listener():
    lst = Listener(TOPICS, name="daq_test_listener")
    yield lst
    lst.close()


def stamps_ns(msgs):
    return np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs])


def wait_matched(node, timeout=10.0):
    """Until the listener's subscriptions match the node's publishers: messages published
    before that are not delivered (volatile durability)."""
    pubs = [*node.node.range_pubs.values(), node.node.trigger_pub]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in pubs):
            return
        time.sleep(0.02)
    raise AssertionError("the listener never matched the daq's publishers")


def wait_until(condition, timeout):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def daq_errors(listener, text):
    return any(s.level == DiagnosticStatus.ERROR and text in s.message
               for d in listener.messages["/diagnostics"] for s in d.status
               if s.name.startswith("daq"))


@pytest.mark.slow
def test_published_ranges_stamps_and_edges_match_the_emulated_stream(listener):
    """Every frame the device sends, published once, in order, with its stamp and edges. On a
    busy machine (make test-repeat LOAD=2) as on a lab PC given rtprio: the device (the
    emulator's thread) at SCHED_FIFO, the daq's reader at its documented thread_priority
    (docs/realtime.md); at the default scheduler the reader fell 38 of 12,150 samples
    behind."""
    emulator = DaqEmulator(waveform)
    emulator.thread_priority = 20
    node = InProcessNode(DaqNode, **{"serial.port": emulator.path, "lag_s": 0.002,
                                     "thread_priority": 10})
    try:
        assert node.state == "active"
        wait_matched(node)
        emulator.start()  # from the first frame on, everything must arrive
        # 12 s of the device's data, however long this host takes to read and deliver it
        assert wait_until(lambda: len(emulator.log.frames) >= 12_000, 120.0)
        emulator.close()
        sent_count = len(emulator.log.frames)
        health = node.node.acquisition.health
        assert wait_until(lambda: health.samples["tip"] >= sent_count, 60.0), \
            (health.samples, sent_count)
        # delivery may trail: let the subscriber catch up before the publisher goes
        listener.wait_for(lambda m: len(m["laser/mid"]) >= sent_count, 60.0)
    finally:
        node.close()
    sent = emulator.log.frames
    with listener.lock:
        tips = list(listener.messages["laser/tip"])
        mids = list(listener.messages["laser/mid"])
        edges = list(listener.messages["trigger"])
    # nothing lost: one message per frame sent, in order
    assert len(tips) == len(mids) == len(sent) >= 12_000
    for msgs, channel in ((tips, 0), (mids, 1)):
        got = np.array([m.range for m in msgs], dtype=np.float32)
        counts = [f.frame.counts[channel] for f in sent]
        expected = SCALING.ranges(counts, ADC).astype(np.float32)
        assert np.array_equal(got, expected)
        # which is the waveform within one ADC count
        truth = np.array([waveform(f.t)[0][channel] for f in sent])
        assert np.abs(SCALING.ranges(truth, ADC) - got).max() <= SCALING.resolution_m(ADC)
        assert all(m.header.frame_id == f"laser_{('tip', 'mid')[channel]}" for m in msgs[:10])
    ns = stamps_ns(tips)
    settled = ns[2000:]  # the clock's first estimate takes a second
    assert np.abs(np.diff(settled) - 1_000_000).max() <= 1_000  # one period, within 1 us
    # the trigger's edges: half a sample before the samples where the level changes, without
    # the lasers' lag
    levels = [f.frame.digital & 1 for f in sent]
    changes = [i for i in range(1, len(levels)) if levels[i] != levels[i - 1]]
    assert [e.source for e in edges] == [("falling", "rising")[levels[i]] for i in changes]
    for edge, i in zip(edges, changes, strict=True):
        stamp = edge.header.stamp.sec * 10**9 + edge.header.stamp.nanosec
        if i >= 2000:
            assert stamp - 2_000_000 + 500_000 == pytest.approx(ns[i], abs=1_000)


def test_a_damaged_stream_is_resynchronised_counted_and_never_published_wrong(listener):
    emulator = DaqEmulator(waveform)
    node = InProcessNode(DaqNode, **{"serial.port": emulator.path})
    health = node.node.acquisition.health
    try:
        wait_matched(node)
        emulator.start()
        assert wait_until(lambda: health.samples["tip"] >= 500, 60.0)
        for fault, amount in (("garbage_bytes", 200), ("flip_bits", 10), ("truncate", 10),
                              ("drop", 10), ("skip_sequence", 7)):
            with emulator.lock:
                setattr(emulator.faults, fault, amount)
            # the damage sent, and intact frames after it
            sent = len(emulator.log.frames)
            assert wait_until(lambda f=fault, n=sent + amount: not getattr(emulator.faults, f)
                              and len(emulator.log.frames) >= n + 300, 60.0)
        emulator.close()
        intact = [f for f in emulator.log.frames if f.intact]
        # everything the node could read read, and a diagnostics report counting it all
        assert wait_until(lambda: health.samples["tip"] >= len(intact) - 50, 60.0), \
            (health.samples, len(intact))
        assert listener.wait_for(lambda m: daq_counters(m).get("lost_frames", 0) >= 27, 30.0)
    finally:
        node.close()
    expected = set(SCALING.ranges([f.frame.counts[0] for f in intact], ADC)
                   .astype(np.float32).tolist())
    with listener.lock:
        tips = [m.range for m in listener.messages["laser/tip"]]
        values = daq_counters(listener.messages)
    # every value published is an intact frame's
    assert set(np.array(tips, dtype=np.float32).tolist()) <= expected
    assert len(tips) >= len(intact) - 50
    assert values["lost_frames"] >= 10 + 7 + 10  # dropped, skipped, truncated/flipped
    assert values["crc_errors"] > 0


def daq_counters(messages) -> dict[str, int]:
    """The damage counters of the daq's latest diagnostics report."""
    reports = [s for d in messages["/diagnostics"] for s in d.status if s.name.startswith("daq")]
    if not reports:
        return {}
    return {kv.key: int(kv.value) for kv in reports[-1].values
            if kv.key in ("lost_frames", "crc_errors", "lost_samples")}


def test_a_stall_is_measured_on_the_nodes_clock_reported_once_and_clears(listener):
    """A silence of the device is a stall once ``stall_s`` of the node's clock passed without
    data, reported at once (an ERROR on /diagnostics) and once, and cleared when data comes
    back. On a simulated clock that moves only when the test says: the host's scheduling, slow
    or fast, changes nothing."""
    clock = SimulatedClock()
    emulator = DaqEmulator(waveform)
    node = InProcessNode(DaqNode, node_kwargs={"clock": clock},
                         **{"serial.port": emulator.path, "stall_s": 0.1})
    daq = node.node
    health = daq.acquisition.health

    def reader_checked() -> None:
        """Until the reader thread has checked for a stall at the clock's present time."""
        passes = daq.reader_passes
        assert wait_until(lambda: daq.reader_passes >= passes + 2, 30.0)

    try:
        emulator.start()
        assert wait_until(lambda: health.samples["tip"] > 200, 30.0)
        with emulator.lock:
            emulator.faults.hold = True
        # all that was sent read, at the clock's frozen instant
        assert wait_until(lambda: health.samples["tip"] == len(emulator.log.frames), 30.0)
        reader_checked()
        clock.advance(0.099)
        reader_checked()
        assert not health.stalled and health.stalls == 0  # not yet: 99 ms of silence
        clock.advance(0.002)
        assert listener.wait_for(lambda m: daq_errors(listener, "no data"), 30.0)
        assert health.stalled and health.stalls == 1
        assert health.stall_detected_after_s == pytest.approx(0.101, abs=1e-9)
        clock.advance(1.0)
        reader_checked()
        assert health.stalls == 1  # reported once
        before = health.samples["tip"]
        with emulator.lock:
            emulator.faults.hold = False
        assert wait_until(lambda: not health.stalled and health.samples["tip"] > before + 200,
                          30.0)
        assert health.stalls == 1
    finally:
        node.close()
        emulator.close()


def test_an_unplugged_daq_never_crashes_and_comes_back(listener, tmp_path):
    link = tmp_path / "flm_daq"
    first = DaqEmulator(waveform)
    link.symlink_to(first.path)
    node = InProcessNode(DaqNode, **{"serial.port": str(link)})
    try:
        first.start()
        health = node.node.acquisition.health
        assert wait_until(lambda: health.samples["tip"] > 200, 30.0)
        first.unplug()
        assert listener.wait_for(lambda m: daq_errors(listener, "device lost")
                                 or daq_errors(listener, "no data"), 3.0)
        assert node.state == "active"
        with listener.lock:
            before = len(listener.messages["laser/tip"])
        second = DaqEmulator(waveform)
        link.unlink()
        link.symlink_to(second.path)
        second.start()
        assert listener.wait_for(lambda m: len(m["laser/tip"]) > before + 500, 5.0)
        second.close()
    finally:
        node.close()


def test_a_daq_absent_at_start_is_tried_again_until_it_comes(listener, tmp_path):
    """With autostart, a device that cannot be opened at start (not plugged in yet, or busy)
    is tried again every reconnect_period_s, as after a loss: the node comes up by itself."""
    link = tmp_path / "flm_daq"
    node = InProcessNode(DaqNode, **{"serial.port": str(link), "reconnect_period_s": 0.2})
    emulator = DaqEmulator(waveform)
    try:
        assert node.state == "unconfigured" and "configure" in node.node.last_error
        link.symlink_to(emulator.path)
        emulator.start()
        assert wait_until(lambda: node.state == "active", 30.0)
        assert listener.wait_for(lambda m: len(m["laser/tip"]) > 200, 30.0)
    finally:
        emulator.close()
        node.close()


@pytest.mark.skipif(__import__("importlib").util.find_spec("nidaqmx") is not None,
                    reason="nidaqmx is installed")
def test_a_missing_driver_fails_configure_with_what_to_install(listener):
    node = InProcessNode(DaqNode, backend="nidaqmx")
    try:
        assert node.state == "unconfigured"
        assert "pip install nidaqmx" in node.node.last_error
    finally:
        node.close()


def test_ctrl_c_ends_the_daq_cleanly_across_processes(listener, ros_env):
    emulator = DaqEmulator(waveform)
    proc = subprocess.Popen([shutil.which("daq"), "--ros-args", "-p",
                             f"serial.port:={emulator.path}"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        emulator.start()
        assert listener.wait_for(lambda m: len(m["laser/tip"]) > 1000, 10.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
        emulator.close()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
