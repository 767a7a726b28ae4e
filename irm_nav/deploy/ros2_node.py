"""The ROS 2 node: /scan, /odom and /goal_pose in, /cmd_vel out every control step.

    python -m irm_nav.deploy.ros2_node --ros-args -p export_dir:=runs/<run>/export [-p backend:=onnx]
        [-p scan_timeout:=0.3] [-p odom_timeout:=0.3] [-p mount_yaw:=0.0] [-p v_limit:=0.5] [-p w_limit:=1.0]
        [-p scan_topic:=/scan] [-p odom_topic:=/odom] [-p goal_topic:=/goal_pose] [-p cmd_topic:=/cmd_vel]

Everything it decides is `controller.Controller`'s (tested without ROS); this module only
wires it to rclpy, the one module of the package that imports rclpy. The timer runs at the
policy's control rate (card.json's control_dt, 10 Hz for the paper's runs); a stop (no goal,
a stale scan or odometry, a scan that does not cover the field of view) publishes a zero
Twist and logs its reason when the reason changes.
"""

from __future__ import annotations

import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from irm_nav.deploy import policy as policies
from irm_nav.deploy.controller import Controller


class IrmNavNode(Node):
    def __init__(self):
        super().__init__("irm_nav")
        p = {name: self.declare_parameter(name, default).value for name, default in (
            ("export_dir", ""), ("backend", "onnx"), ("scan_timeout", 0.3), ("odom_timeout", 0.3), ("mount_yaw", 0.0),
            ("v_limit", -1.0), ("w_limit", -1.0), ("scan_topic", "/scan"), ("odom_topic", "/odom"), ("goal_topic", "/goal_pose"),
            ("cmd_topic", "/cmd_vel"))}
        if not p["export_dir"]:
            raise SystemExit("set the parameter export_dir to the folder python -m experiments.export wrote")
        exported = policies.load(p["export_dir"], p["backend"])
        limit = lambda v: None if v < 0 else v  # a negative limit: training's v_max / w_max
        self.controller = Controller(exported.act, exported.contract, p["scan_timeout"], p["odom_timeout"], p["mount_yaw"],
                                     limit(p["v_limit"]), limit(p["w_limit"]))
        self.publisher = self.create_publisher(Twist, p["cmd_topic"], 10)
        self.create_subscription(LaserScan, p["scan_topic"], lambda m: self.controller.on_scan(m, self.now()), qos_profile_sensor_data)
        self.create_subscription(Odometry, p["odom_topic"], lambda m: self.controller.on_odom(m, self.now()), 10)
        self.create_subscription(PoseStamped, p["goal_topic"], lambda m: self.controller.on_goal(m, self.now()), 10)
        self.create_timer(exported.contract.control_dt, self.tick)
        self.reason = ""
        self.get_logger().info(f"{exported.card['algo']} policy from {p['export_dir']} ({p['backend']}), {1 / exported.contract.control_dt:g} Hz")

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def tick(self) -> None:
        decision = self.controller.step(self.now())
        msg = Twist()
        msg.linear.x, msg.angular.z = decision.twist.linear_x, decision.twist.angular_z
        self.publisher.publish(msg)
        if (decision.reason or "") != self.reason:
            self.reason = decision.reason or ""
            self.get_logger().info(f"stop: {self.reason}" if self.reason else "driving")

    def stop(self) -> None:
        self.publisher.publish(Twist())


def main(args=None) -> None:
    rclpy.init(args=args)
    node = IrmNavNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
