"""Publishes contract JointState messages on ``joint_states`` until interrupted (test helper),
through flm's one node main (flm_common.node_main.run_node), which takes a Ctrl-C however it
lands: a SIGINT that shut the context down while rclpy built a wait set once ended the helper's
own spin loop with an RCLError traceback and status 1 (make test-repeat LOAD=2)."""

import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState

from flm_common.contract import JOINT_NAME, TOPIC_JOINT_STATES
from flm_common.node_main import run_node
from flm_common.ros_qos import qos_profile


class JointStatePublisher(Node):
    def __init__(self) -> None:
        super().__init__("joint_state_publisher_helper")
        self.pub = self.create_publisher(JointState, TOPIC_JOINT_STATES.name,
                                         qos_profile(TOPIC_JOINT_STATES))
        self.count = 0
        self.create_timer(0.01, self.tick)

    def tick(self) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = [JOINT_NAME]
        msg.position = [0.001 * self.count]
        msg.velocity = [0.5]
        msg.effort = [0.25]
        self.pub.publish(msg)
        self.count += 1


if __name__ == "__main__":
    sys.exit(run_node(JointStatePublisher, sys.argv))
