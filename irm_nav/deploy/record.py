"""A simulated episode recorded as a robot would record it: at each control step the scan of
the env's own beams (beams that hit nothing written as +inf, as a driver reports a lost
return), odometry from the base's pose, and the command the policy gave; the goal once, before
the first step. For testing the robot side (`replay`) against the simulator.

Message times: scan and odometry at step k at t0 + k * control_dt, its command 1 ms later
(the time the policy took), the goal 50 ms before the first scan.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import jax
import numpy as np

from irm_nav.envs import robot, sensors
from irm_nav.deploy import bag

T0_NS = 1_000_000_000  # the first scan's time
COMMAND_DELAY_NS = 1_000_000
GOAL_LEAD_NS = 50_000_000


class Recording(NamedTuple):
    path: Path
    actions: np.ndarray  # (steps, 2) the policy's actions in the simulator
    commands: np.ndarray  # (steps, 2) their (v, w)
    outcome: int  # the env's outcome code at the end (irm_nav.envs.GOAL, ...)
    steps: int


def record_episode(env, act: Callable, start, yaw: float, goal, path: str | Path, max_steps: int | None = None) -> Recording:
    """Plays `act` (observation -> action, the JAX policy) from (start, yaw) to `goal` in
    `env` and writes the bag at `path`. The env's lidar must be noise-free, so that the
    recorded scan is the one the policy read."""
    c = env.config
    if c.lidar_noise_std or c.lidar_dropout:
        raise ValueError("record with env.lidar_noise_std=0 and env.lidar_dropout=0: the bag's scan is the beams cast again, without noise")
    dt_ns, limit = int(round(c.control_dt * 1e9)), c.max_steps if max_steps is None else max_steps
    fov = np.radians(c.lidar_fov_deg)
    angle_min, increment = float(sensors.beam_angles(c.lidar_beams, fov)[0]), fov / c.lidar_beams
    step, ranges, policy = jax.jit(env.step), jax.jit(env.lidar_ranges), jax.jit(act)
    state = jax.jit(env.reset_to)(np.asarray(start, np.float32), np.float32(yaw), np.asarray(goal, np.float32))
    messages = [bag.Message("/goal_pose", T0_NS - GOAL_LEAD_NS, bag.goal_msg(T0_NS - GOAL_LEAD_NS, *np.asarray(goal, float)))]
    actions, commands, previous = [], [], None
    for k in range(limit + 1):
        t = T0_NS + k * dt_ns
        data = state.pipeline_state
        pos, heading = np.asarray(env.base_pose(data)[0], float), float(env.base_pose(data)[1])
        # odometry's twist: the motion since the last step (a wheel-odometry estimate)
        v_odo, w_odo = (0.0, 0.0) if previous is None else (
            float(np.hypot(*(pos - previous[0]))) / c.control_dt, float(np.angle(np.exp(1j * (heading - previous[1])))) / c.control_dt)
        beams = np.asarray(ranges(data, jax.random.PRNGKey(0)), np.float32)
        beams = np.where(beams >= c.lidar_max_range, np.inf, beams)
        messages += [bag.Message("/scan", t, bag.scan_msg(t, angle_min, increment, beams, c.lidar_min_range, c.lidar_max_range, c.control_dt)),
                     bag.Message("/odom", t, bag.odometry_msg(t, pos[0], pos[1], heading, v_odo, w_odo))]
        if float(state.done) > 0 or k == limit:
            break
        action = np.asarray(policy(state.obs))
        v, w = (float(x) for x in robot.action_to_command(action, c.v_max, c.w_max))
        messages.append(bag.Message("/cmd_vel", t + COMMAND_DELAY_NS, bag.twist_msg(v, w)))
        actions.append(action)
        commands.append((v, w))
        previous = (pos, heading)
        state = step(state, action)
    bag.write(path, messages)
    return Recording(Path(path), np.array(actions), np.array(commands), int(state.info["outcome"]), len(actions))
