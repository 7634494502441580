#!/usr/bin/env python3
"""Prints the suite's live explanations from rclpy (needs ROS 2 Jazzy and the
longicontrol_msgs package built from msgs/ and sourced). Run while the suite runs on the same
ROS_DOMAIN_ID (./scripts/demo keeps discovery on this machine: run it with
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, or ROS_STATIC_PEERS, to listen from another host)."""

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from longicontrol_msgs.msg import Explanation


class Listener(Node):
    def __init__(self):
        super().__init__("explanation_listener")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(Explanation, "/longicontrol/explanation", self.on_explanation, qos)

    def on_explanation(self, e: Explanation):
        top = max(zip(e.feature_names, e.shap_values), key=lambda p: abs(p[1]))
        self.get_logger().info(
            f"step {e.step}: action {e.policy_action:+.3f} = base {e.base_value:+.3f} + "
            f"sum(SHAP) {sum(e.shap_values):+.3f}; strongest: {top[0]} {top[1]:+.3f}")


def main():
    rclpy.init()
    rclpy.spin(Listener())


if __name__ == "__main__":
    main()
