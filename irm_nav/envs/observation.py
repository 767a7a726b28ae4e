"""The observation the policy sees, built once here for the simulator and for a real robot
(irm_nav/deploy turns a LaserScan into the same vector).

    [0 : n_bins]    lidar sectors: the minimum range over the beams of each of n_bins equal
                    sectors of the field of view, sector 0 on the robot's right (-fov/2),
                    angles increasing to the left; a beam without a return reads lidar_max_range
    [n_bins]        distance to the goal (m)
    [n_bins + 1]    heading error to the goal (rad, the goal's bearing minus the yaw, in [-pi, pi])
    [n_bins + 2:]   the previous command (v in m/s, w in rad/s): the last action as commanded,
                    before the servos ramp toward it

With `normalize_obs` (training's setting) the sectors are divided by lidar_max_range (or
lidar_obs_range where set: the scale a policy was trained with), the distance by the arena's diagonal, the heading by pi and the command by (v_max, w_max), so
every entry lies in about [-1, 1].
"""

from __future__ import annotations

from jax import numpy as jp


def build(config, sectors, position, yaw, goal, command, arena_diagonal: float) -> tuple[jp.ndarray, jp.ndarray]:
    """(the observation, the goal's distance) from the pooled sectors (m), the robot's (x, y)
    and yaw, the goal's (x, y) and the previous command (v, w)."""
    to_goal = goal - position
    distance = jp.linalg.norm(to_goal)
    heading = wrap(jp.arctan2(to_goal[1], to_goal[0]) - yaw)
    raw = jp.concatenate([sectors, jp.stack([distance, heading]), command])
    return (normalize(config, raw, arena_diagonal) if config.normalize_obs else raw), distance


def scale(config, arena_diagonal: float) -> jp.ndarray:
    """The divisor of each entry of a raw observation that normalises it."""
    return jp.concatenate([jp.full(config.n_bins, config.lidar_scale()), jp.array([arena_diagonal, jp.pi, config.v_max, config.w_max])])


def normalize(config, raw: jp.ndarray, arena_diagonal: float) -> jp.ndarray:
    """A raw observation (the layout above, in metres and radians) as training sees it."""
    return raw / scale(config, arena_diagonal)


def wrap(angle: jp.ndarray) -> jp.ndarray:
    """An angle in [-pi, pi]."""
    return jp.arctan2(jp.sin(angle), jp.cos(angle))
