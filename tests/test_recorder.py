"""recorder and replay across processes: a live twin recorded, replayed and recorded again gives
the same messages; Ctrl-C and SIGTERM close the bag; SIGKILL loses at most the last second (and
flm reindex makes that bag whole); the
run's configuration is in the bag; a failing disk stops the recorder keeping what it wrote."""

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

from flm_analysis.recorder_node import RecorderNode
from flm_common.bag.reader import open_bag, typestore

sys.path.insert(0, os.path.dirname(__file__))
from bag_readers import read_by_others
from diagnostic_msgs.msg import DiagnosticArray
from ros_listener import Listener
from sensor_msgs.msg import Range

from flm_common import contract

#: what a recorder in the root namespace writes of its own at the start, for viewers: the
#: robot description and the fixed frames, once each (flm_common.bag.frames)
DESCRIBED = {"/robot_description": 1, "/tf_static": 1}

#: the processes the running test started (start()), ended after it whatever happened: a
#: failed test once left its recorders running for hours, and one of them later shared a test
#: run's ROS domain (domains come from process ids) and put its status on another's graph
STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _end_what_the_test_started():
    yield
    while STARTED:
        proc = STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)


def start(env, executable, namespace=None, **params):
    args = [shutil.which(executable), "--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    STARTED.append(proc)
    return proc


def finish(proc, sig=signal.SIGINT, timeout=20):
    """Stop ``proc`` with ``sig`` (None: wait for it to end by itself)."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=timeout)
    assert "Traceback" not in err, err
    return proc.returncode, err


def canonical(bag, topic):
    """The topic's messages, re-serialized by rosbags: padding bytes are not part of a message."""
    store = typestore()
    msgtype = bag.topics[topic]
    return [bytes(store.serialize_cdr(m, msgtype)) for _, m in bag.messages(topic)]


def recorded(messages, bag, topic):
    """How many messages of ``topic`` (its stored name) the recorder writing ``bag`` last
    reported on /diagnostics (-1: no report yet)."""
    counts = [int(kv.value) for d in messages["/diagnostics"] for s in d.status
              if s.name.endswith("recorder: bag") and s.hardware_id == str(bag)
              for kv in s.values if kv.key == topic]
    return counts[-1] if counts else -1


def wait_recorded_all(listener, bag, topic, count=None, timeout=60.0):
    """Until the recorder of ``bag`` has ``count`` messages of ``topic``, or (``count`` None,
    its sources ended) the same number in two reports in a row: everything sent is in."""
    def done(messages):
        reports = [int(kv.value) for d in messages["/diagnostics"] for s in d.status
                   if s.name.endswith("recorder: bag") and s.hardware_id == str(bag)
                   for kv in s.values if kv.key == topic]
        if count is not None:
            return bool(reports) and reports[-1] >= count
        return len(reports) >= 2 and reports[-1] == reports[-2] > 0
    assert listener.wait_for(done, timeout), \
        f"{bag}: {recorded(listener.messages, bag, topic)} of {topic} recorded"


def wait_file(path, timeout=20):
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert path.exists(), f"{path} never appeared"


@pytest.mark.slow
def test_record_replay_record_again_gives_the_same_messages(ros_env, tmp_path):
    """Recorded in /flm (topics stored fully qualified, as `ros2 bag record` stores them),
    replayed by a replay node in /rig2, which republishes under its own namespace."""
    first, second = tmp_path / "first", tmp_path / "second"
    listener = Listener([(contract.TOPIC_DIAGNOSTICS, DiagnosticArray)], name="recorder_watcher")
    try:
        recorder = start(ros_env, "recorder", "/flm", bag=first, **{"run.payload_kg": 0.18})
        wait_file(first)
        # the twin's clock starts once the recorder has subscribed to every topic of it
        twin = start(ros_env, "twin", "/flm", wait_for_subscribers_s=60.0,
                     autostart_move_at_s=0.5, stop_after_s=3.0)
        assert finish(twin, None, timeout=60)[0] == 0
        wait_recorded_all(listener, first, "/flm/laser/tip")
        code, _ = finish(recorder, signal.SIGTERM)  # SIGTERM closes the bag as Ctrl-C does
        assert code == 0
        a = open_bag(first)
        recorder = start(ros_env, "recorder", "/rig2", bag=second)
        wait_file(second)
        replay = start(ros_env, "replay", "/rig2", bag=first, wait_for_subscribers_s=20.0)
        assert finish(replay, None, timeout=60)[0] == 0
        for topic in ("laser/tip", "laser/mid", "joint_states", "trigger"):
            wait_recorded_all(listener, second, f"/rig2/{topic}", a.counts[topic])
        assert finish(recorder)[0] == 0
    finally:
        listener.close()
    b = open_bag(second)
    assert not a.truncated and not b.truncated
    assert read_by_others(first)["/flm/laser/tip"] == a.counts["laser/tip"]
    assert read_by_others(second)["/rig2/laser/tip"] == b.counts["laser/tip"]
    assert "/diagnostics" in a.topics and "/flm/twin/cable_tensions" in a.topics
    assert a.counts["laser/tip"] >= 2990 and a.counts["trigger"] == 2
    for topic in ("laser/tip", "laser/mid", "joint_states", "hub/reference", "trigger",
                  "hub/moving", "twin/cable_tensions", "twin/deflection_curve"):
        assert canonical(a, topic) == canonical(b, topic), topic
    # the run's configuration: the recorder's run.* and the twin's own parameters
    assert a.custom_data["run.payload_kg"] == "0.18"
    twin_params = json.loads(a.custom_data["node.twin"])
    assert twin_params["preset"] == "nominal" and twin_params["cable_pairs"] == 1


@pytest.mark.slow
@pytest.mark.fault_drill
def test_a_killed_recorder_loses_at_most_the_last_second(ros_env, tmp_path):
    bag = tmp_path / "killed"
    recorder = start(ros_env, "recorder", bag=bag, nodes="['']")
    wait_file(bag)
    listener = Listener([(contract.TOPIC_LASER_TIP, Range)], name="killed_watcher")
    twin = start(ros_env, "twin", wait_for_subscribers_s=60.0)
    try:
        # a few seconds of data recorded (the recorder subscribed before the twin began)
        assert listener.wait_for(lambda m: len(m["laser/tip"]) > 3000, 120.0)
    finally:
        listener.close()
    killed_at = time.time_ns()
    recorder.send_signal(signal.SIGKILL)
    recorder.communicate(timeout=10)
    finish(twin)
    contents = open_bag(bag)
    assert contents.truncated
    stamps, _ = contents.raw("laser/tip")
    assert len(stamps) > 1000
    assert killed_at - stamps[-1] <= 1_000_000_000  # bag time = arrival time
    # made whole by flm reindex, it opens in rosbags and mcap with every message kept
    #
    run = subprocess.run([shutil.which("flm"), "reindex", str(bag)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0 and "repaired (mcap)" in run.stdout, run.stderr
    assert read_by_others(bag)["/laser/tip"] == len(stamps)


def test_an_existing_bag_is_never_overwritten(ros_env, tmp_path):
    (tmp_path / "exists").mkdir()
    proc = start(ros_env, "recorder", bag=tmp_path / "exists", nodes="['']")
    code, err = finish(proc, None)
    assert code == 1 and "exists" in err


@pytest.mark.fault_drill
def test_a_failing_disk_stops_the_recorder_and_keeps_what_was_written(tmp_path, monkeypatch):
    from flm_common.bag import mcap_writer as mcap_bag

    monkeypatch.setattr(mcap_bag, "CHUNK_BYTES", 2_000)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = RecorderNode(context=context, parameter_overrides=[
        Parameter("bag", value=str(tmp_path / "full")), Parameter("nodes", value=[""]),
        Parameter("topics", value=["laser/tip"])])
    keep = node._keeper(0)
    from synthetic_bags import EPOCH_NS, range_msg

    for k in range(200):
        keep(range_msg(EPOCH_NS + k * 1_000_000, "laser_tip", 0.1))
    real_write = os.write

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(node.recording.writer._mcap._io, "write", lambda data: full(0, data))
    for k in range(200, 400):
        keep(range_msg(EPOCH_NS + k * 1_000_000, "laser_tip", 0.1))
    del real_write
    assert node.recording.failed and "No space left" in node.recording.failed
    # how much was kept, and a failing exit status for run_node
    # how much was kept, in a bag made whole at once
    kept = re.search(r"the bag is closed with the (\d+) messages on the disk \((\d+) were "
                     r"stored\)", node.recording.failed)
    assert kept, node.recording.failed
    assert node.exit_code == 1
    assert not context.ok()
    node.destroy_node()
    contents = open_bag(tmp_path / "full")
    stamps, _ = contents.raw("laser/tip")
    assert 100 <= len(stamps) <= 200  # what reached the disk before it filled up
    assert read_by_others(tmp_path / "full") == {"/laser/tip": len(stamps), **DESCRIBED}
    # the count said: every laser sample on the disk and the description written at the start
    assert len(stamps) + sum(DESCRIBED.values()) == int(kept.group(1)) \
        and int(kept.group(2)) > len(stamps)


sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))


def test_a_recorder_held_up_for_seconds_loses_nothing(tmp_path):
    """4,000 tip samples (4 s of the rig's, four times the contract's depth of 1,000) arrive
    while nothing spins the recorder (as when its thread waits on a flush to a loaded disk):
    every one is in the bag, its subscriptions keeping RECORD_HISTORY unread messages. The
    source keeps its own history as deep, so that only the recorder's is tested; rosbags reads
    the bag back."""
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile
    from synthetic_bags import EPOCH_NS, range_msg

    from flm_analysis.recorder_node import RECORD_HISTORY
    from flm_common.ros_qos import qos_profile

    count = 4_000
    assert RECORD_HISTORY >= count > contract.TOPIC_LASER_TIP.qos.depth
    context = rclpy.Context()
    rclpy.init(context=context)
    node = RecorderNode(context=context, parameter_overrides=[
        Parameter("bag", value=str(tmp_path / "held")), Parameter("nodes", value=[""]),
        Parameter("topics", value=["laser/tip"])])
    source = rclpy.create_node("tip_source", context=context)
    qos: QoSProfile = qos_profile(contract.TOPIC_LASER_TIP)
    qos.depth = RECORD_HISTORY
    pub = source.create_publisher(Range, contract.TOPIC_LASER_TIP.name, qos)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pub.get_subscription_count() == 1, "the recorder never subscribed"
    for k in range(count):
        pub.publish(range_msg(EPOCH_NS + k * 1_000_000, "laser_tip", 0.1))
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + 60.0
    while node.recording.counts[contract.TOPIC_LASER_TIP.name] < count \
            and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    got = node.recording.counts[contract.TOPIC_LASER_TIP.name]
    executor.shutdown()
    source.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    assert got == count
    assert read_by_others(tmp_path / "held") == {"/laser/tip": count, **DESCRIBED}


@pytest.mark.slow
def test_the_compare_node_reports_each_live_move(ros_env, tmp_path):
    from synthetic_bags import write_run

    write_run(tmp_path / "bag", duration_s=6.0)
    out = tmp_path / "live"
    compare = start(ros_env, "compare", out=out, reference=tmp_path / "bag", after_s=2.0)
    probe = Listener([], name="compare_probe")
    try:  # the compare node listens to every topic it measures before the replay begins
        topics = [spec.name for spec in (contract.TOPIC_LASER_TIP, contract.TOPIC_LASER_MID,
                                         contract.TOPIC_JOINT_STATES,
                                         contract.TOPIC_HUB_REFERENCE, contract.TOPIC_TRIGGER)]
        assert probe.wait_for(lambda _: all(probe.node.count_subscribers(f"/{t}") > 0
                                            for t in topics), 60.0), finish(compare)[1]
    finally:
        probe.close()
    replay = start(ros_env, "replay", bag=tmp_path / "bag", wait_for_subscribers_s=20.0)
    assert finish(replay, None, timeout=60)[0] == 0
    deadline = time.monotonic() + 10
    while not (out / "move_001" / "compare.json").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert finish(compare)[0] == 0
    result = json.loads((out / "move_001" / "compare.json").read_text())
    reference, live = result["runs"]
    # the replayed move is the reference's: the same figures
    assert live["peak_mm"]["tip"] == pytest.approx(reference["peak_mm"]["tip"], rel=1e-3)
    assert live["frequency_hz"] == pytest.approx(reference["frequency_hz"], rel=0.01)


def test_sqlite3_on_request(tmp_path):
    from synthetic_bags import EPOCH_NS, range_msg

    context = rclpy.Context()
    rclpy.init(context=context)
    node = RecorderNode(context=context, parameter_overrides=[
        Parameter("bag", value=str(tmp_path / "db")), Parameter("storage", value="sqlite3"),
        Parameter("nodes", value=[""]), Parameter("topics", value=["laser/tip"]),
        Parameter("run.notes", value="sqlite")])
    keep = node._keeper(0)
    for k in range(50):
        keep(range_msg(EPOCH_NS + k * 1_000_000, "laser_tip", 0.1 + 1e-4 * k))
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    contents = open_bag(tmp_path / "db")
    assert contents.storage == "sqlite3" and contents.counts["laser/tip"] == 50
    assert read_by_others(tmp_path / "db") == {"/laser/tip": 50, **DESCRIBED}
    assert contents.custom_data["run.notes"] == "sqlite"
    assert [round(m.range, 4) for _, m in contents.messages("laser/tip")][:3] == \
        [0.1, 0.1001, 0.1002]


def test_replay_paces_the_bag_on_its_clock(tmp_path):
    """On a simulated clock, a replay at twice the speed publishes every message of the bag
    and takes exactly half the bag's span of the clock: the pacing, not this host's speed,
    decides."""
    from synthetic_bags import write_run

    from flm_analysis.replay_node import ReplayNode
    from flm_common.clock import SimulatedClock

    write_run(tmp_path / "bag", duration_s=3.0)
    contents = open_bag(tmp_path / "bag")
    stored = [t for t in contents.topics if t not in contents.aliases]
    times = [int(t) for topic in stored for t in contents.raw(topic)[0]]
    clock = SimulatedClock()
    start = clock.monotonic()
    context = rclpy.Context()
    rclpy.init(context=context)
    node = ReplayNode(clock=clock, context=context, parameter_overrides=[
        Parameter("bag", value=str(tmp_path / "bag")), Parameter("rate", value=2.0),
        Parameter("delay_s", value=0.0), Parameter("exit_at_end", value=False)])
    try:
        assert node.done.wait(60.0)
        assert node.published == len(times)
        span = (max(times) - min(times)) * 1e-9
        assert clock.monotonic() - start == pytest.approx(span / 2.0, abs=1e-6)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_node_that_ends_itself_on_a_failure_exits_non_zero():
    """flm_common.node_main.run_node returns the node's exit_code (the recorder's on a full
    disk), not 0."""
    from rclpy.node import Node

    from flm_common.node_main import run_node

    class Failing(Node):
        def __init__(self) -> None:
            super().__init__("failing_node")
            self.exit_code = 0
            self.create_timer(0.05, self._fail)

        def _fail(self) -> None:
            self.exit_code = 1
            rclpy.try_shutdown()

    assert run_node(Failing, ["failing_node"]) == 1


def test_the_set_up_file_is_stored_with_the_bag_and_a_contradiction_refused(tmp_path):
    """the recorder's ``setup`` file goes into the bag's custom_data (read back with
    rosbags); run.* parameters that contradict it, or a file that cannot be used, stop the
    recorder before it writes anything."""
    from rosbags.rosbag2 import Reader

    from flm_common.node_main import StartupError
    from flm_common.rig_setup import load_setup

    setup = tmp_path / "setup.yaml"
    setup.write_text("cable_pairs: 2\npayload_kg: 0.06\nsecond_pair_x_m: 0.1\nnote: bench\n")

    def recorder(name, **more):
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            return RecorderNode(context=context, parameter_overrides=[
                Parameter("bag", value=str(tmp_path / name)), Parameter("nodes", value=[""]),
                Parameter("topics", value=["laser/tip"]), Parameter("setup", value=str(setup)),
                *[Parameter(k, value=v) for k, v in more.items()]]), context
        except StartupError:
            rclpy.try_shutdown(context=context)
            raise

    node, context = recorder("bag", **{"run.cable_pairs": 2})
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    with Reader(tmp_path / "bag") as reader:
        stored = reader.storage.metadata.custom
    assert stored["setup"] == load_setup(setup).to_yaml()
    assert stored["setup_file"] == str(setup.resolve())
    with pytest.raises(StartupError, match=r"run\.cable_pairs 1 contradicts the set-up file"):
        recorder("contradicted", **{"run.cable_pairs": 1})
    setup.write_text("cable_pairs: 2\npayload_kg: 0.06\n")
    with pytest.raises(StartupError, match="second_pair_x_m"):
        recorder("incomplete")
    assert not (tmp_path / "contradicted").exists() and not (tmp_path / "incomplete").exists()


def test_thread_priority_puts_the_recorders_spin_at_sched_fifo_and_diagnostics_say_so(
        ros_env, tmp_path):
    """ros2_control's thread_priority, here: the thread that spins the subscriptions (the
    main thread) runs at SCHED_FIFO as the kernel reports it (/proc: the policy field of
    proc(5)), and /diagnostics says what the recorder got."""
    listener = Listener([(contract.TOPIC_DIAGNOSTICS, DiagnosticArray)], name="rt_watcher")
    try:
        recorder = start(ros_env, "recorder", bag=tmp_path / "rt", thread_priority=10)
        wait_file(tmp_path / "rt")

        def said(messages):
            return any(kv.key == "scheduling" and kv.value == "SCHED_FIFO priority 10"
                       for d in messages["/diagnostics"] for s in d.status
                       if s.name.startswith("recorder") for kv in s.values)
        assert listener.wait_for(said, 30.0)
        fields = Path(f"/proc/{recorder.pid}/stat").read_text().rsplit(")", 1)[1].split()
        assert int(fields[41 - 3]) == os.SCHED_FIFO  # field 41, counted from 1 after (comm)
        assert int(fields[40 - 3]) == 10  # rt_priority
        code, err = finish(recorder)
        assert code == 0 and "subscriptions: SCHED_FIFO priority 10" in err
    finally:
        listener.close()
