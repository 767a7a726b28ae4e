"""Actions and velocity commands: an action in [-1, 1]^2 -> the (linear.x, angular.z) of a
geometry_msgs/Twist within the robot's limits, and a command back to the action that gives it
(to drive the simulator with a robot's commands)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irm_nav.envs import robot
from irm_nav.deploy.contract import Contract


class Twist(NamedTuple):
    linear_x: float  # m/s, forward
    angular_z: float  # rad/s, positive to the left

    @classmethod
    def stop(cls) -> "Twist":
        return cls(0.0, 0.0)


def limits(contract: Contract, v_limit: float | None = None, w_limit: float | None = None) -> tuple[float, float]:
    """The command's bounds: the training's v_max and w_max, or the robot's own where lower."""
    v = contract.v_max if v_limit is None else min(float(v_limit), contract.v_max)
    w = contract.w_max if w_limit is None else min(float(w_limit), contract.w_max)
    if v < 0 or w < 0:
        raise ValueError(f"velocity limits must be >= 0, got v_limit={v_limit}, w_limit={w_limit}")
    return v, w


def from_action(contract: Contract, action, v_limit: float | None = None, w_limit: float | None = None) -> Twist:
    """The training's map (robot.action_to_command: v in [0, v_max], never backwards; w in
    [-w_max, w_max]), then clipped to the robot's limits."""
    v, w = (float(x) for x in robot.action_to_command(np.asarray(action, np.float32), contract.v_max, contract.w_max))
    v_hi, w_hi = limits(contract, v_limit, w_limit)
    return Twist(float(np.clip(v, 0.0, v_hi)), float(np.clip(w, -w_hi, w_hi)))


def to_action(contract: Contract, twist: Twist) -> np.ndarray:
    """The action whose command is `twist` (inverse of the training's map)."""
    return np.array([2.0 * twist.linear_x / contract.v_max - 1.0, twist.angular_z / contract.w_max], np.float32)
