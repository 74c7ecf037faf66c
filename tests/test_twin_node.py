"""The twin across processes, as a lab user's tools see it: every contract topic with its type,
QoS, frames and units; the hub services; and `flm simulate --bag` equal to the live node."""

import math
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState, Range, TimeReference
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker

from flm_common import contract
from flm_common.move_validation import MoveLimits, MoveRejected, validate_move
from flm_common.stamps import header_stamp_ns

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from ros_listener import Listener

TOPICS = [(contract.TOPIC_JOINT_STATES, JointState), (contract.TOPIC_HUB_REFERENCE, JointState),
          (contract.TOPIC_HUB_MOVING, Bool), (contract.TOPIC_LASER_TIP, Range),
          (contract.TOPIC_LASER_MID, Range), (contract.TOPIC_TRIGGER, TimeReference),
          (contract.TOPIC_TWIN_CURVE, Marker), (contract.TOPIC_TWIN_TENSIONS, JointState),
          (contract.TOPIC_TWIN_CABLES, Marker)]


def start_twin(env, **params):
    # the rate limit has its own test; here commands follow each other at once
    args = [shutil.which("twin"), "--ros-args"]
    for key, value in {"commands.min_interval_s": 0.0, **params}.items():
        args += ["-p", f"{key}:={value}"]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    return err


@pytest.fixture
def listener():
    from diagnostic_msgs.msg import DiagnosticArray

    lst = Listener([*TOPICS, (contract.TOPIC_DIAGNOSTICS, DiagnosticArray)])
    yield lst
    lst.close()


def test_a_shaped_hub_move_for_the_twins_own_residual_modes(ros_env, listener):
    """move.shaper on the twin node, move.shaper_hz 0: the shaper is designed for the modes
    that carry the tip's residual in the twin's configuration, as flm shape designs (the
    paper preset with one pair: its second mode, 12.6 Hz, then its first, convolved); the
    answer gives the whole duration, and hub/moving and the trigger span it."""
    from flm_common.input_shaper import ShaperSpec
    from flm_common.trajectory import Move345
    from flm_sim.design.residual_modes import shaper_modes
    from flm_sim.twin.parameters import twin_config

    params = {"preset": "paper", "cable_pairs": 1, "move.shaper": "zvd"}
    (hz, zeta), *more = shaper_modes(twin_config(params), Move345(0.0, math.radians(45.0), 1.0))
    assert round(hz, 1) == 12.6 and len(more) == 1
    spec = ShaperSpec("zvd", hz, zeta, tuple(more))
    proc = start_twin(ros_env, **params)
    try:
        listener.call(SetBool, "hub/enable", SetBool.Request(data=True))
        answer = listener.call(Trigger, "hub/move", Trigger.Request())
        assert listener.wait_for(lambda m: len(m["trigger"]) >= 2, 30)
    finally:
        stop(proc)
    duration = 1.0 + spec.delay
    assert answer.success and answer.message == (
        f"accepted: 0.000 -> 45.000 deg in {duration:g} s (the 1 s 3-4-5 move with the "
        f"{spec.describe()}: +{duration - 1.0:.4g} s)")
    rise, fall = (m.time_ref.sec + 1e-9 * m.time_ref.nanosec
                  for m in listener.messages["trigger"][:2])
    assert fall - rise == pytest.approx(duration, abs=0.005)  # the first to the last setpoint


@pytest.mark.slow
def test_every_contract_topic_with_its_type_qos_frames_and_units(ros_env, listener):
    proc = start_twin(ros_env, wait_for_subscribers_s=60.0, autostart_move_at_s=0.3)
    try:
        done = listener.wait_for(lambda m: len(m["trigger"]) >= 2 and len(m["/diagnostics"]) >= 1,
                                 timeout=120)
        listener.wait_for(lambda m: len(m["hub/moving"]) >= 3, timeout=30)
        # the twin holds the move's end: a loaded listener may have the trigger's fall before
        # the joint states of the move's last milliseconds
        at_end = listener.wait_for(
            lambda m: bool(m["joint_states"])
            and abs(m["joint_states"][-1].position[0] - math.pi / 4) <= 1e-6, timeout=30)
        listener.wait_for(lambda m: any(kv.key == "cable_state" for d in m["/diagnostics"]
                                        for kv in d.status[0].values), timeout=30)
        msgs = dict(listener.messages)
        infos = {name: listener.node.get_publishers_info_by_topic(name)
                 for name in ("laser/tip", "trigger", "hub/moving", "joint_states")}
    finally:
        err = stop(proc)
    cables = [d for d in msgs["/diagnostics"]
              if any(kv.key == "cable_state" for kv in d.status[0].values)]
    assert done, (sorted((k, len(v)) for k, v in msgs.items()), err)
    for spec, _ in TOPICS:
        assert msgs.get(spec.name), f"nothing on {spec.name}"
    js = msgs["joint_states"][-1]
    assert list(js.name) == [contract.JOINT_NAME]
    assert at_end, js.position  # the move was made, in rad
    assert js.position[0] == pytest.approx(math.pi / 4, abs=1e-6)
    for topic, frame in (("laser/tip", "laser_tip"), ("laser/mid", "laser_mid")):
        r = msgs[topic][-1]
        assert r.header.frame_id == frame and r.radiation_type == Range.INFRARED
        assert (r.min_range, r.max_range) == pytest.approx((0.05, 0.15))
        assert abs(r.range - contract.LASER_STANDOFF_M) < 0.001  # metres, at the standoff
    rising, falling = msgs["trigger"][:2]
    assert (rising.source, falling.source) == ("rising", "falling")
    t = [m.time_ref.sec + 1e-9 * m.time_ref.nanosec for m in (rising, falling)]
    assert t[1] - t[0] == pytest.approx(1.0, abs=1.5e-3)
    assert rising.header.stamp == rising.time_ref
    assert [m.data for m in msgs["hub/moving"][-2:]] == [True, False]
    assert msgs["twin/deflection_curve"][-1].header.frame_id == "hub_link"
    assert list(msgs["twin/cable_tensions"][-1].name) == ["pair1_pos", "pair1_neg"]
    assert msgs["/diagnostics"][-1].status[0].name.startswith("twin")
    # what it rings at, as flm modes reports it: nominal steel, one pair without pretension,
    # one cable pulling at a time (flm_sim.physics.cable_state)
    assert cables, "no /diagnostics with the cable state"
    reported = {kv.key: kv.value for kv in cables[-1].status[0].values}
    assert reported["cable_state"] == "one_cable"
    assert float(reported["first_mode_hz"]) == pytest.approx(18.53, abs=0.01)
    for name, info in infos.items():
        spec = next(t for t in contract.TOPICS if t.name == name)
        qos = info[0].qos_profile
        assert qos.reliability == ReliabilityPolicy.RELIABLE
        assert (qos.durability == DurabilityPolicy.TRANSIENT_LOCAL) == spec.qos.transient_local


@pytest.mark.slow
def test_hub_services_and_their_rejections(ros_env, listener):
    proc = start_twin(ros_env, **{"limits.max_velocity_rad_s": 1.0})
    try:
        disarmed = listener.call(Trigger, "hub/move", Trigger.Request())
        armed = listener.call(SetBool, "hub/enable", SetBool.Request(data=True))
        first = listener.call(Trigger, "hub/move", Trigger.Request())
        again = listener.call(Trigger, "hub/move", Trigger.Request())
        stopped = listener.call(Trigger, "hub/stop", Trigger.Request())
        listener.wait_for(lambda m: m["hub/moving"] and not m["hub/moving"][-1].data, 5)
        off = listener.call(SetBool, "hub/enable", SetBool.Request(data=False))
        refused = listener.call(Trigger, "hub/move", Trigger.Request())
        listener.call(SetBool, "hub/enable", SetBool.Request(data=True))
        rebooted = listener.call(Trigger, "hub/reboot", Trigger.Request())
    finally:
        stop(proc)
    # 45 deg in 1 s peaks at 1.47 rad/s: over this twin's 1.0 rad/s limit, with the message
    # the shared validation gives (hub_driver gives the same)
    with pytest.raises(MoveRejected) as expected:
        validate_move(0.0, math.pi / 4, 1.0, MoveLimits(-math.pi, math.pi, 1.0, 10.0), False)
    assert not disarmed.success and "torque is off; call hub/enable" in disarmed.message
    assert armed.success and armed.message == "torque on, armed"
    assert (first.success, first.message) == (False, str(expected.value))
    assert not again.success
    assert stopped.success and stopped.message == "not moving"
    assert off.success and not refused.success and "torque is off" in refused.message
    assert rebooted.success


@pytest.mark.slow
def test_simulate_bag_equals_the_live_node_message_for_message(ros_env, listener, tmp_path):
    # the twin's clock starts once this test's listener has matched every topic, and it runs
    # until this listener has had every stamped topic past the compared window (a twin that
    # stopped by itself could exit before a loaded listener had all its messages delivered)
    # a little slower than wall time (speed 1 would stamp wall time, not simulated time): a
    # listener on a loaded host (the suite runs on both cores) keeps up with 1 kHz, not always
    # with 2 (the twin's reliable history is 1,000 messages deep)
    params = {"speed": 0.9, "wait_for_subscribers_s": 60.0, "autostart_move_at_s": 0.3,
              "noise_seed": 7, "cable_pairs": 2}
    proc = start_twin(ros_env, **params)

    def ns(msg):
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec

    def epoch(messages):
        # simulated time 0 on the wall clock: the first laser sample's stamp (t = 0)
        return ns(messages["laser/tip"][0])

    def past_the_window(messages):
        return messages["laser/tip"] and all(
            messages[spec.name] and ns(messages[spec.name][-1]) - epoch(messages) > 1_550_000_000
                   # the topics published all along (hub/reference only while moving)
                   for spec, _ in TOPICS
                   if spec.name not in ("hub/moving", "trigger", "hub/reference")) \
            and len(messages["trigger"]) >= 2

    try:
        assert listener.wait_for(past_the_window, 120.0)
    finally:
        stop(proc)
    live_epoch = epoch(listener.messages)
    assert live_epoch > 1_700_000_000 * 10**9  # the wall time at the start, not 0
    bag = tmp_path / "run"
    done = subprocess.run([shutil.which("flm"), "simulate", "--bag", str(bag), "--t-end", "1.6",
                           "--move-at", "0.3", "--seed", "7", "--pairs", "2",
                           "--epoch-ns", str(live_epoch),  # stamped as the live run was
                           "--namespace", "/"],  # as the live twin ran: in the root
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    from bag_readers import read_by_others

    read_by_others(bag)  # rosbags and the mcap package agree on every message
    recorded = {}
    with Reader(bag) as reader:
        for conn, ts, raw in reader.messages():
            recorded.setdefault(conn.topic, []).append((ts, bytes(raw)))
    # compare messages, not CDR bytes: a serializer leaves its alignment padding undefined
    window_ns = live_epoch + 1_500_000_000
    compared = 0
    for spec, cls in TOPICS:
        live = list(listener.messages[spec.name])
        from_bag = [deserialize_message(raw, cls) for ts, raw in recorded["/" + spec.name]
                    if ts <= window_ns]
        if spec.name != "hub/moving":
            live = [m for m in live
                    if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec <= window_ns]
        assert len(live) == len(from_bag), spec.name
        assert live == from_bag, spec.name
        compared += len(live)
    assert compared > 4000  # 1.5 s: 3000 laser samples, 375 joint states, ...


@pytest.mark.slow
def test_live_lasers_are_stamped_at_1khz_without_gaps(ros_env):
    """3 s of both lasers from the live twin: every sample there, exactly one DAQ period
    apart on the simulation clock. Read as the recorder reads them (raw bytes, the recorder's
    history, an EventsExecutor; the stamps decoded afterwards): on a busy machine a listener
    decoding in its callback fell behind and lost samples. (How promptly they arrive on the
    wall clock is a figure of benchmarks/bench_twin_live.py, not of a test.)"""
    lasers = [(contract.TOPIC_LASER_TIP, Range), (contract.TOPIC_LASER_MID, Range)]
    listener = Listener(lasers, name="laser_listener", raw=True)
    try:
        # no waiting for subscribers: this listener takes only the lasers (the twin would wait
        # its whole wait_for_subscribers_s for the other topics' subscribers); the samples it
        # gets, from whichever came first, must follow each other without a gap
        proc = start_twin(ros_env, autostart_move_at_s=2.0)
        try:
            assert listener.wait_for(lambda m: len(m["laser/mid"]) >= 3_001, timeout=120)
        finally:
            stop(proc)
    finally:
        listener.close()
    for topic in ("laser/tip", "laser/mid"):
        msgs = listener.messages[topic][:3_001]
        ns = np.array([header_stamp_ns(m) for m in msgs])
        assert np.all(np.abs(np.diff(ns) - 1_000_000) <= 1)  # 1 ms, +-1 ns of rounding
