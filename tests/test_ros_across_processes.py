"""A broken ROS 2 install (wheels, RMW, discovery) fails here, before any node test."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from sensor_msgs.msg import JointState

from flm_common.contract import JOINT_NAME, TOPIC_JOINT_STATES
from flm_common.ros_qos import qos_profile

HELPER = Path(__file__).parent / "helpers" / "publish_joint_state.py"


def test_joint_states_cross_two_processes(ros_env):
    proc = subprocess.Popen([sys.executable, str(HELPER)], env=ros_env)
    received: list[JointState] = []
    rclpy.init()
    node = rclpy.create_node("joint_state_listener")
    try:
        node.create_subscription(JointState, TOPIC_JOINT_STATES.name, received.append,
                                 qos_profile(TOPIC_JOINT_STATES))
        deadline = time.monotonic() + 20.0
        while len(received) < 5 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    assert len(received) >= 5
    msg = received[-1]
    assert list(msg.name) == [JOINT_NAME]
    assert list(msg.velocity) == [0.5]
    assert list(msg.effort) == [0.25]
    positions = [m.position[0] for m in received]
    assert positions == sorted(positions)
