"""Publishes contract JointState messages on ``joint_states`` until interrupted (test helper)."""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState

from flm_common.contract import JOINT_NAME, TOPIC_JOINT_STATES
from flm_common.ros_qos import qos_profile


def main() -> None:
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("joint_state_publisher_helper")
    pub = node.create_publisher(JointState, TOPIC_JOINT_STATES.name,
                                qos_profile(TOPIC_JOINT_STATES))
    count = [0]

    def tick() -> None:
        msg = JointState()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.name = [JOINT_NAME]
        msg.position = [0.001 * count[0]]
        msg.velocity = [0.5]
        msg.effort = [0.25]
        pub.publish(msg)
        count[0] += 1

    node.create_timer(0.01, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
