"""``flm view`` against a Foxglove WebSocket client (tests/foxglove_client.py, written from the
protocol's specification): a bag's laser messages arrive with the values rosbags reads from the
same bag, a live graph's with the values published, with the robot description and the frames;
and the server listens on localhost only unless opened."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from flm_common.robot_description import urdf

sys.path.insert(0, str(Path(__file__).parent))
from foxglove_client import collect
from process_output import OutputWatcher

STORE = get_typestore(Stores.ROS2_JAZZY)
TIP = "/flm/laser/tip"
DEADLINE_S = 60.0


def start_view(*args: str) -> tuple[subprocess.Popen, OutputWatcher, int]:
    proc = subprocess.Popen([shutil.which("flm"), "view", "--port", "0", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = OutputWatcher(proc.stdout)
    line = out.wait_for("serving on ws://", DEADLINE_S)
    port = int(re.search(r"ws://[\d.]+:(\d+)", line).group(1))
    return proc, out, port


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def ranges(payloads: list[bytes]) -> list[tuple[int, float]]:
    out = []
    for data in payloads:
        msg = STORE.deserialize_cdr(data, "sensor_msgs/msg/Range")
        out.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, float(msg.range)))
    return out


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    from synthetic_bags import write_run

    path = tmp_path_factory.mktemp("view") / "run"
    write_run(path, duration_s=2.0, namespace="flm")  # flm's writer, the bringup's names
    return path


@pytest.mark.slow
def test_the_live_graph_arrives_in_foxglove_with_the_values_published():
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Range

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("view_test_source", namespace="/flm", context=context)
    publisher = node.create_publisher(Range, "laser/tip", QoSProfile(depth=1000))
    proc, out, port = start_view()
    sent: dict[int, float] = {}

    def publish_some(k0: int) -> None:
        for k in range(k0, k0 + 20):
            msg = Range(radiation_type=Range.INFRARED, min_range=0.05, max_range=0.15)
            msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + k // 1000, (k % 1000) * 10**6
            msg.header.frame_id = "laser_tip"
            msg.range = 0.1 + 1e-5 * k
            # what a Range carries: a float32
            sent[(100 + k // 1000) * 10**9 + (k % 1000) * 10**6] = float(np.float32(msg.range))
            publisher.publish(msg)

    import threading

    running = True

    def feed() -> None:
        k = 0
        while running:
            publish_some(k)
            k += 20
            time.sleep(0.05)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        got = collect(port, [TIP], lambda r: len(r.messages[TIP]) >= 50, DEADLINE_S)
    finally:
        running = False
        feeder.join(timeout=5)
        stop(proc)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    received = ranges([p for _, p in got.messages[TIP]])
    assert len(received) >= 50, out.text()
    assert all(sent[stamp] == value for stamp, value in received)


@pytest.mark.slow
def test_a_bag_arrives_in_foxglove_with_the_values_rosbags_reads(bag):
    with Reader(bag) as reader:
        conn = [c for c in reader.connections if c.topic == TIP]
        expected = ranges([bytes(raw) for _, _, raw in reader.messages(connections=conn)])
    proc, out, port = start_view("--bag", str(bag), "--speed", "0")
    assert "ws://127.0.0.1:" in out.text()  # closed to the network unless --open-network
    try:
        got = collect(port, [TIP, "/flm/robot_description", "/tf", "/flm/joint_states"],
                      lambda r: len(r.messages[TIP]) >= len(expected) and
                      r.messages["/flm/robot_description"] and r.messages["/tf"],
                      DEADLINE_S)
    finally:
        stop(proc)
    assert got.channels[TIP]["encoding"] == "cdr"
    assert got.channels[TIP]["schemaName"] == "sensor_msgs/msg/Range"
    assert got.channels[TIP]["schemaEncoding"] == "ros2msg"
    assert ranges([p for _, p in got.messages[TIP]]) == expected
    # log time = the bag's receive time, as a player would stamp it
    assert [t for t, _ in got.messages[TIP]] == sorted(t for t, _ in got.messages[TIP])
    description = STORE.deserialize_cdr(got.messages["/flm/robot_description"][0][1],
                                        "std_msgs/msg/String").data
    assert description == urdf()
    assert got.channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert got.messages["/flm/joint_states"], "the joint states (and from them the hub's frame)"
    assert proc.returncode == 0, out.text()


def test_a_bag_that_cannot_be_read_is_one_clear_line_before_anything_is_served(tmp_path):
    done = subprocess.run([shutil.which("flm"), "view", "--bag", str(tmp_path / "missing")],
                          capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 2 and "serving" not in done.stdout
    assert done.stderr.strip().splitlines() == [
        f"flm view: error: {tmp_path / 'missing'}: no such bag"]
