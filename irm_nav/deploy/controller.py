"""The robot-side loop without ROS: LaserScan, Odometry and goal PoseStamped messages in (with
the time each arrived), a velocity command out at every control step. `ros2_node` forwards
rclpy's messages and clock to it; tests and `replay` feed it recorded ones (any objects with
the messages' fields: rclpy's and rosbags' classes alike).

At each `step(now)` it drives only when it has a goal, a scan no older than `scan_timeout`
and odometry no older than `odom_timeout` (seconds by `now`'s clock), the goal and the
odometry in one frame, and a scan covering the policy's field of view; otherwise it returns
a stop (a zero command) and the reason. Inside the goal radius it stops too, as training's
episode ends there. The command it returns (a stop included) is the previous command of the
next observation, as training's observation holds the last command given.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np

from irm_nav.deploy import scan as scans
from irm_nav.deploy import twist as twists
from irm_nav.deploy.contract import Contract


class Decision(NamedTuple):
    twist: twists.Twist  # what to publish
    reason: str | None  # why it stops; None while the policy drives
    observation: np.ndarray | None = None  # the raw observation the policy read
    action: np.ndarray | None = None  # its action in [-1, 1]^2


class Pose2D(NamedTuple):
    x: float
    y: float
    yaw: float
    frame: str


def yaw_of(q) -> float:
    """The yaw (rad) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of_odometry(msg) -> Pose2D:
    p = msg.pose.pose
    return Pose2D(float(p.position.x), float(p.position.y), yaw_of(p.orientation), msg.header.frame_id)


def pose_of_goal(msg) -> Pose2D:
    p = msg.pose
    return Pose2D(float(p.position.x), float(p.position.y), yaw_of(p.orientation), msg.header.frame_id)


class Controller:
    def __init__(self, act: Callable, contract: Contract, scan_timeout: float = 0.3, odom_timeout: float = 0.3, mount_yaw: float = 0.0,
                 v_limit: float | None = None, w_limit: float | None = None):
        """`act`: an exported policy's (raw observation, state) -> (action, command, state).
        `mount_yaw`: the scanner's yaw on the base (rad, positive to the left). `v_limit`,
        `w_limit`: the robot's own bounds where lower than training's v_max, w_max."""
        if scan_timeout <= 0 or odom_timeout <= 0:
            raise ValueError(f"timeouts must be > 0 s, got scan_timeout={scan_timeout}, odom_timeout={odom_timeout}")
        self.act, self.contract = act, contract
        self.scan_timeout, self.odom_timeout, self.mount_yaw = float(scan_timeout), float(odom_timeout), float(mount_yaw)
        self.v_limit, self.w_limit = twists.limits(contract, v_limit, w_limit)
        self.scan: tuple[scans.Scan, float] | None = None
        self.odom: tuple[Pose2D, float] | None = None
        self.goal: Pose2D | None = None
        self.previous = twists.Twist.stop()
        self.state = None  # the policy's memory (runner.Runner's state); None starts an episode over

    def on_scan(self, msg, now: float) -> None:
        self.scan = (scans.from_msg(msg), float(now))

    def on_odom(self, msg, now: float) -> None:
        self.odom = (pose_of_odometry(msg), float(now))

    def on_goal(self, msg, now: float) -> None:
        """A new goal; a recurrent policy starts over from its initial state."""
        del now
        self.goal = pose_of_goal(msg)
        self.state = None

    def step(self, now: float) -> Decision:
        decision = self._decide(float(now))
        self.previous = decision.twist
        return decision

    def _decide(self, now: float) -> Decision:
        stop = lambda reason, obs=None: Decision(twists.Twist.stop(), reason, obs)
        if self.goal is None:
            return stop("no goal yet")
        if self.scan is None or self.odom is None:
            return stop(f"no {'scan' if self.scan is None else 'odometry'} yet")
        for name, (_, t), timeout in (("scan", self.scan, self.scan_timeout), ("odometry", self.odom, self.odom_timeout)):
            if now - t > timeout:
                return stop(f"{name} stale: {now - t:.3f} s old > {timeout:g} s")
        pose = self.odom[0]
        if self.goal.frame and pose.frame and self.goal.frame != pose.frame:
            return stop(f"the goal is in frame {self.goal.frame!r} but odometry in {pose.frame!r}; they must be one frame")
        try:
            obs = scans.observation(self.contract, self.scan[0], (pose.x, pose.y, pose.yaw), (self.goal.x, self.goal.y),
                                    self.previous, self.mount_yaw)
        except scans.ScanError as error:
            return stop(str(error))
        if obs[self.contract.n_bins] < self.contract.goal_radius:
            return stop("goal reached", obs)
        action, _, self.state = self.act(obs, self.state)
        return Decision(twists.from_action(self.contract, action, self.v_limit, self.w_limit), None, obs, np.asarray(action))
