"""A recorded bag through the robot-side loop: its /scan, /odom and /goal_pose fed to a
`controller.Controller` at the times they were recorded, and a control step at each recorded
/cmd_vel, whose command the step's is compared with."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from irm_nav.deploy import bag
from irm_nav.deploy.controller import Controller
from irm_nav.deploy.policy import Exported


class Replay(NamedTuple):
    times: np.ndarray  # (N,) s: each recorded /cmd_vel's time
    recorded: np.ndarray  # (N, 2) its (linear.x, angular.z)
    replayed: np.ndarray  # (N, 2) the controller's command at that time
    reasons: list  # (N,) the controller's reason to stop, None where it drove


def replay(path: str | Path, exported: Exported, scan_timeout: float = 0.3, odom_timeout: float = 0.3, mount_yaw: float = 0.0) -> Replay:
    messages = bag.read(path)
    controller = Controller(exported.act, exported.contract, scan_timeout, odom_timeout, mount_yaw)
    feed = {"/scan": controller.on_scan, "/odom": controller.on_odom, "/goal_pose": controller.on_goal}
    times, recorded, replayed, reasons = [], [], [], []
    for m in messages:
        now = m.time_ns * 1e-9
        if m.topic in feed:
            feed[m.topic](m.msg, now)
            continue
        decision = controller.step(now)
        times.append(now)
        recorded.append((m.msg.linear.x, m.msg.angular.z))
        replayed.append(tuple(decision.twist))
        reasons.append(decision.reason)
    return Replay(np.array(times), np.array(recorded).reshape(-1, 2), np.array(replayed).reshape(-1, 2), reasons)
