"""The vibration controller's fault drills end to end on the emulated rig, as a lab runs them:
`flm emulate` (a virtual H54 and serial DAQ backed by the twin), `flm bringup rig --controller
GAINS` (hub_driver, daq, vibration_controller, recorder), `flm move --arm --controller`. Each
drill is a controlled move:

1. a hostile stream beside the controller: malformed, NaN, out-of-limit, beyond the
   correction's bound, jumping and stale setpoints at 1 kHz on hub/setpoint_stream;
2. a laser reading NaN mid-move (a foreign sample on laser/tip, as an unplugged sensor's
   REP-117 NaN): the controller goes on with the mid laser's observer until the tip reads
   again, and says so;
3. the controller killed (SIGKILL) mid-move.

Whatever happens, the arm ends held at the move's target within the limits, the trigger low,
hub_driver counts every refused setpoint, and the bag says what happened (hub/result's
"controller fallback", the controller's /diagnostics: the laser it controlled without). The
outside references: the servo's own readback (joint_states from the emulated H54's Present
Position) and the bag as rosbags and the mcap reader read it. Control quality is the
benchmark's (benchmarks/bench_control.py)."""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

sys.path.insert(0, str(Path(__file__).parent))
from bag_readers import read_by_others
from process_output import WatchedProcess
from ros_listener import Listener
from test_emulated_rig import NODE_PRIORITY, Emulator, wait_ready

from flm_common import contract
from flm_common.bag.reader import open_bag
from flm_common.message_templates import encode_ranges
from flm_common.realtime import ask_for_fifo

FLM = shutil.which("flm") or "flm"
#: the stream's correction bound (hub_driver.yaml's stream.max_correction_deg) [rad]
BOUND = math.radians(10.0)


def named(spec: contract.TopicSpec) -> contract.TopicSpec:
    return dataclasses.replace(spec, name="/flm/" + spec.name.lstrip("/"))


#: the hostile stream's thread (below the rig's nodes at 50)
HOSTILE_PRIORITY = 40


class Hostile:
    """A node of the test's that publishes garbage on hub/setpoint_stream at ~1 kHz."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("hostile", context=self.context)
        self.pub = self.node.create_publisher(JointTrajectory, "/flm/hub/setpoint_stream", 10)
        self.sent = 0
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _point(self, k: int) -> JointTrajectory:
        t = 0.001 * k
        kinds = [
            ("hub_joint", [math.nan], [0.0], [0.0], t),  # not finite
            ("hub_joint", [math.radians(60.0)], [0.0], [0.0], t),  # beyond the bound
            ("hub_joint", [0.5], [50.0], [0.0], t),  # too fast
            ("hub_joint", [0.5], [0.0], [500.0], t),  # too hard
            ("hub_joint", [0.5], [0.0], [0.0], t - 5.0),  # stale
            ("wrong_joint", [0.5], [0.0], [0.0], t),  # malformed
            ("hub_joint", [0.5, 0.6], [0.0], [0.0], t),  # malformed
        ]
        name, pos, vel, acc, at = kinds[k % len(kinds)]
        sec = math.floor(at)
        return JointTrajectory(joint_names=[name], points=[JointTrajectoryPoint(
            positions=pos, velocities=vel, accelerations=acc,
            time_from_start=Duration(sec=sec, nanosec=int((at - sec) * 1e9)))])

    def _run(self) -> None:
        # test equipment, as the measuring side of a load test: at SCHED_FIFO (below the rig's
        # nodes), so that the other workers' load does not thin the flood
        ask_for_fifo(HOSTILE_PRIORITY)
        k = 0
        while not self._stop.is_set():
            self.pub.publish(self._point(k))
            self.sent += 1
            k += 1
            time.sleep(0.001)

    def start(self) -> None:
        """Once hub_driver and the recorder match this publisher (a flood before discovery
        reaches nobody)."""
        deadline = time.monotonic() + 30.0
        while self.pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert self.pub.get_subscription_count() >= 2, "hub_driver never matched the stream"
        self.thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def controlled_move(env: dict[str, str], target_deg: float, during=None
                    ) -> subprocess.CompletedProcess[str]:
    """`flm move --controller` to ``target_deg`` in 1 s; ``during``: called once the move
    runs (in this thread, while flm move waits)."""
    proc = subprocess.Popen([FLM, "move", "--arm", "--controller", "--target-deg",
                             str(target_deg), "--duration", "1", "--timeout", "20",
                             "--discovery-timeout", "60"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if during is not None:
        during()
    out, err = proc.communicate(timeout=90)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def settled(listener: Listener, diagnostics: str) -> None:
    """Until hub_driver says no controlled move runs (a fallback's blend is over)."""
    def done(m) -> bool:
        for msg in m[diagnostics][-3:]:
            for status in msg.status:
                if status.name.endswith(": servo"):
                    values = {kv.key: kv.value for kv in status.values}
                    if values.get("controlled_move") in ("ended", "none yet"):
                        return True
        return False

    assert listener.wait_for(done, 30.0), "the controlled move did not end within 30 s"


def servo_status(listener: Listener, diagnostics: str) -> dict[str, str]:
    with listener.lock:
        for msg in reversed(listener.messages[diagnostics]):
            for status in msg.status:
                if status.name.endswith(": servo"):
                    return {kv.key: kv.value for kv in status.values}
    return {}


def held_at(listener: Listener, joints: str, target_deg: float) -> None:
    """The servo's readback, now: at the target (within 0.5 deg) and at rest."""
    with listener.lock:
        start = len(listener.messages[joints])
    assert listener.wait_for(lambda m: len(m[joints]) > start + 50, 20.0)
    with listener.lock:
        last = listener.messages[joints][-50:]
    angles = np.array([m.position[0] for m in last])
    assert np.abs(np.degrees(angles) - target_deg).max() < 0.5, np.degrees(angles)
    assert np.ptp(angles) < math.radians(0.05)


def within_limits(listener: Listener, joints: str, since: int, start_deg: float,
                  target_deg: float) -> None:
    """Every readback since message ``since``: between the move's start and target, give or
    take the correction's bound (the hostile 60 deg, the runaway of a controller left alone,
    never reached the servo); the velocity and acceleration rules are the stream's unit
    tests' (test_setpoint_stream), a readback's 1 ms timing jitter too coarse for them."""
    with listener.lock:
        q = np.degrees([m.position[0] for m in listener.messages[joints][since:]])
    lo, hi = sorted((start_deg, target_deg))
    bound = math.degrees(BOUND)
    assert q.min() >= lo - bound and q.max() <= hi + bound, (q.min(), q.max())


@pytest.mark.slow
@pytest.mark.fault_drill
@pytest.mark.alone  # the emulated rig's processes in real time: one at a time with the others
def test_the_controllers_fault_drills_on_the_emulated_rig(tmp_path):
    env = dict(os.environ)
    gains = tmp_path / "gains.yaml"
    # the gain file flm control design writes (its printout is the benchmark's and the
    # design's tests'), made here in-process: the same design, the same file
    from flm_sim.commands.control import CONTROLLER_NODE
    from flm_sim.design.vibration_control import design_lqg
    from flm_sim.physics.config import preset

    design = design_lqg(preset("nominal", {"cables.pairs": 0}))
    parameters = {f"lqg.{k}": v for k, v in design.gains.as_parameters().items()}
    gains.write_text(yaml.safe_dump({CONTROLLER_NODE: {"ros__parameters": {
        **parameters, "lqg.laser_lag_s": design.laser_lag_s}}}))
    emulator = Emulator(env, tmp_path / "dev")
    bag = tmp_path / "rig"
    # a short tail: the drills are about the ends, not the damping; the controller's step at
    # the lab PC's real-time priority, as the rig's other nodes (test_emulated_rig.NODE_PRIORITY)
    proc = WatchedProcess([FLM, "bringup", "rig", "--bag", str(bag), "--controller",
                           str(gains), "--set", "hub_driver.stream.tail_s=0.3",
                           "--set", "vibration_controller.tail_s=0.3",
                           "--set", f"vibration_controller.thread_priority={NODE_PRIORITY}",
                           *emulator.sets], env=env)
    tip, joints = named(contract.TOPIC_LASER_TIP), named(contract.TOPIC_JOINT_STATES)
    diagnostics = contract.TOPIC_DIAGNOSTICS
    listener = Listener([(tip, Range), (joints, JointState), (diagnostics, DiagnosticArray),
                         (named(contract.TOPIC_HUB_MOVING), Bool)], name="drill_watcher")
    hostile = None
    try:
        wait_ready(proc, listener, tip.name)
        proc.err.wait_for("gains loaded", 60.0)

        # 1. a hostile stream beside the controller
        hostile = Hostile()
        hostile.start()
        since = len(listener.messages[joints.name])
        move = controlled_move(env, 45.0)
        hostile.stop()
        hostile_sent, hostile = hostile.sent, None
        assert "hub/move" in move.stdout or "hub/trajectory" in move.stdout, move.stdout
        assert "accepted" in move.stdout, move.stdout + move.stderr
        settled(listener, diagnostics.name)
        held_at(listener, joints.name, 45.0)
        within_limits(listener, joints.name, since, 0.0, 45.0)
        # a flood of 1 kHz beside the controller's 500 Hz overflows the stream's queue (depth
        # 50) now and then and loses some on the way
        # (the controller's too: the hub may fall back); every one taken in was refused
        refused = int(servo_status(listener, diagnostics.name)["stream_setpoints_refused"])
        assert refused >= 100 and hostile_sent > 1000, (refused, hostile_sent)

        # 2. a laser reads NaN mid-move: the injector is heard before the move (discovery on
        # a loaded host can take longer than a move)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        injector = rclpy.create_node("unplugged", context=ctx)
        nan_pub = injector.create_publisher(Range, tip.name, 10)
        deadline = time.monotonic() + 30.0  # the controller and the recorder match it
        while nan_pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert nan_pub.get_subscription_count() >= 2

        def nan_on_tip() -> None:
            assert listener.wait_for(lambda m: any(b.data for b in m["/flm/hub/moving"][-1:]),
                                     20.0)
            time.sleep(0.3)
            now = injector.get_clock().now().nanoseconds
            for k in range(5):
                nan_pub.publish(encode_ranges([now + k * 1_000_000], "laser_tip",
                                              [math.nan])[0])

        since = len(listener.messages[joints.name])
        move = controlled_move(env, 0.0, nan_on_tip)
        injector.destroy_node()
        rclpy.try_shutdown(context=ctx)
        settled(listener, diagnostics.name)
        held_at(listener, joints.name, 0.0)
        within_limits(listener, joints.name, since, 45.0, 0.0)
        # the controller went on without the tip (taking it back at its next sample), or it
        # stopped, on samples come too late or because the hub fell back (a host loaded by the
        # suite's other workers holds DDS's deliveries up): either way it said so, and the hub
        # rode it out
        said = ("laser/tip reads NaN", "control stopped", "the hub fell back")
        deadline = time.monotonic() + 10.0
        while not any(proc.err.seen(text) for text in said):
            assert time.monotonic() < deadline, proc.err.text()[-3000:]
            time.sleep(0.1)
        if move.returncode == 0:  # flm move: the stream went to its end
            assert "fallback" not in move.stdout, move.stdout
            assert proc.err.seen("controlling on laser/mid and the hub alone"), \
                proc.err.text()[-3000:]
        else:
            assert move.returncode == 1 and "fallback" in move.stdout, move.stdout
            assert proc.err.seen("control stopped") or proc.err.seen("the hub fell back")

        # 3. the controller killed mid-move
        def kill_controller() -> None:
            assert listener.wait_for(lambda m: any(b.data for b in m["/flm/hub/moving"][-1:]),
                                     20.0)
            time.sleep(0.3)
            subprocess.run(["pkill", "-KILL", "-f", "bin/vibration_controller"], check=False)

        since = len(listener.messages[joints.name])
        move = controlled_move(env, 45.0, kill_controller)
        assert "fallback" in move.stdout, move.stdout + move.stderr
        settled(listener, diagnostics.name)
        held_at(listener, joints.name, 45.0)
        within_limits(listener, joints.name, since, 0.0, 45.0)
        proc.err.wait_for("vibration_controller ended", 10.0)
        status = servo_status(listener, diagnostics.name)
        assert status["armed"] == "True" and status["torque_enabled"] == "True", status
    finally:
        if hostile is not None:
            hostile.stop()
        listener.close()
        err = proc.stop()
        emulator.stop()
    assert "Traceback" not in err, err
    # the bag: every message readable by rosbags and the mcap package, the fallbacks in it,
    # each move's trigger raised and lowered
    read_by_others(bag)
    recorded = open_bag(bag)
    results = [status.message for _, msg in recorded.messages(contract.TOPIC_HUB_RESULT.name)
               for status in msg.status if status.name == "hub/setpoint_stream"]
    assert sum("fallback" in text for text in results) >= 1, results  # the killed one's
    controller = [status for _, msg in recorded.messages(contract.TOPIC_DIAGNOSTICS.name)
                  for status in msg.status if status.name.startswith("vibration_controller:")]
    lost = [dict((v.key, v.value) for v in status.values).get("lasers_lost", "")
            for status in controller]
    assert any("laser/tip" in text for text in lost) or \
        any(s.message.startswith("stopped: ") for s in controller), \
        sorted({s.message for s in controller})
    edges = [msg.source for _, msg in recorded.messages(contract.TOPIC_TRIGGER.name)]
    assert edges.count(contract.TRIGGER_RISING) == edges.count(contract.TRIGGER_FALLING) >= 3
    assert edges[-1] == contract.TRIGGER_FALLING
