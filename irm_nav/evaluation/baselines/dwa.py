"""`dwa`: the dynamic window approach (Fox, Burgard and Thrun 1997), mapless, lidar only.

It sees only what the learned policies see: the observation's lidar sector ranges, the goal
in polar coordinates and the previous command. At every step:

1. obstacle points: each sector whose range is below the maximum becomes a point at that
   range at the sector's centre angle (`points_per_sector` > 1 spreads copies across the
   sector, where its nearest return may lie; so conservative that a robot beside a wall
   cannot drive along it), in the robot's frame (from the lidar's mount, `env.lidar_xy`:
   0.12 m ahead of the axle on the P3DX, 0.032 m behind it on the TurtleBot3);
2. the dynamic window: v within v_prev +- accel_max * window_dt (and [0, v_max]), w within
   w_prev +- alpha_max * window_dt (and [-w_max, w_max]), sampled on a grid;
3. each (v, w) is rolled forward as an exact unicycle arc for `horizon` s; it is admissible
   if no point enters the robot's footprint rectangle (grown by `margin`) at any of the arc's poses;
4. among the admissible ones, the score heading_weight * heading + progress_weight *
   progress + clearance_weight * clearance + speed_weight * speed picks the command: pi -
   |bearing of the goal from the arc's end| over pi; the distance to the goal the arc
   gains, over v_max * horizon; the arc's smallest clearance capped at `clearance_cap`,
   over that cap; v / v_max. If none is admissible it takes the one that stays clearest.

The default weights are the best row of `tune` below (`python -m experiments.tune_dwa`: every
weighting of TUNING_GRID on the first 200 validation pairs of static_maze, never on the test
pairs; docs/EVALUATION.md has the grid's results).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
from jax import numpy as jp

from irm_nav.envs.robot import RobotSpec


class DWAConfig(NamedTuple):
    heading_weight: float = 0.3
    progress_weight: float = 1.0
    clearance_weight: float = 0.3
    speed_weight: float = 0.3
    horizon: float = 1.0  # s, length of the arcs rolled forward
    arc_steps: int = 10  # poses checked along each arc
    v_samples: int = 5
    w_samples: int = 11
    window_dt: float = 0.1  # s: the window holds what the ramps reach in this time (one control step)
    margin: float = 0.05  # m added to each side of the footprint
    clearance_cap: float = 0.5  # m
    points_per_sector: int = 1


def decode(obs: jp.ndarray, env) -> tuple[jp.ndarray, jp.ndarray, jp.ndarray, jp.ndarray]:
    """(sector ranges (m), goal distance (m), goal bearing (rad), previous (v, w)) from an
    observation (raw or normalised, as the env's config says: NavEnv._observe)."""
    cfg = env.config
    n = cfg.n_bins
    sectors, distance, heading, command = obs[..., :n], obs[..., n], obs[..., n + 1], obs[..., n + 2 : n + 4]
    if cfg.normalize_obs:
        sectors = sectors * cfg.lidar_scale()
        distance = distance * float(np.linalg.norm(env.arena_hi - env.arena_lo))
        heading = heading * jp.pi
        command = command * jp.array([cfg.v_max, cfg.w_max])
    return sectors, distance, heading, command


def obstacle_points(sectors: jp.ndarray, env, per_sector: int) -> tuple[jp.ndarray, jp.ndarray]:
    """(points (n_bins * per_sector, 2) in the robot frame, valid mask): sector j's range at
    `per_sector` angles across its span, from the lidar's mount; sectors reading the maximum
    range hold nothing."""
    cfg = env.config
    mount_x, mount_y = (float(c) for c in env.lidar_xy)
    fov = np.radians(cfg.lidar_fov_deg)
    width = fov / cfg.n_bins
    offsets = np.linspace(0.0, 1.0, per_sector) if per_sector > 1 else np.array([0.5])  # the sector's edges included
    angles = -0.5 * fov + (np.arange(cfg.n_bins)[:, None] + offsets[None]) * width  # (n_bins, per_sector)
    r = jp.repeat(sectors[:, None], per_sector, axis=1)
    x = mount_x + r * jp.cos(angles)
    y = mount_y + r * jp.sin(angles)
    valid = jp.repeat((sectors < cfg.lidar_max_range - 1e-3)[:, None], per_sector, axis=1)
    return jp.stack([x, y], axis=-1).reshape(-1, 2), valid.reshape(-1)


def candidates(command: jp.ndarray, env_config, config: DWAConfig) -> jp.ndarray:
    """(C, 2) (v, w) commands of the dynamic window around the previous command."""
    cfg = env_config
    v0, w0 = command[0], command[1]
    dv, dw = cfg.accel_max * config.window_dt, cfg.alpha_max * config.window_dt
    v = jp.clip(v0 - dv + (2 * dv) * jp.linspace(0.0, 1.0, config.v_samples), 0.0, cfg.v_max)
    w = jp.clip(w0 - dw + (2 * dw) * jp.linspace(0.0, 1.0, config.w_samples), -cfg.w_max, cfg.w_max)
    vv, ww = jp.meshgrid(v, w, indexing="ij")
    return jp.stack([vv.ravel(), ww.ravel()], axis=-1)


def arcs(commands: jp.ndarray, config: DWAConfig) -> jp.ndarray:
    """(C, K + 1, 3) unicycle poses (x, y, yaw) from the origin along each command's arc."""
    t = jp.linspace(0.0, config.horizon, config.arc_steps + 1)
    v, w = commands[:, :1], commands[:, 1:]
    yaw = w * t
    small = jp.abs(w) < 1e-6
    safe_w = jp.where(small, 1.0, w)
    x = jp.where(small, v * t, v / safe_w * jp.sin(yaw))
    y = jp.where(small, 0.0, v / safe_w * (1.0 - jp.cos(yaw)))
    return jp.stack([x, y, yaw], axis=-1)


def arc_clearance(poses: jp.ndarray, points: jp.ndarray, valid: jp.ndarray, margin: float, robot: RobotSpec) -> jp.ndarray:
    """(C, K + 1): distance (m) from the robot's footprint rectangle grown by `margin` to the
    nearest point, per pose of each arc; negative where a point is inside it."""
    cx, cy = robot.footprint_center
    half = jp.asarray(robot.footprint_half) + margin
    c, s = jp.cos(poses[..., 2])[..., None], jp.sin(poses[..., 2])[..., None]
    rel = points - poses[..., None, :2]  # (C, K + 1, P, 2) in the world (the arc's start) frame
    local = jp.stack([c * rel[..., 0] + s * rel[..., 1] - cx, -s * rel[..., 0] + c * rel[..., 1] - cy], axis=-1)
    q = jp.abs(local) - half
    distance = jp.linalg.norm(jp.maximum(q, 0.0), axis=-1) + jp.minimum(jp.max(q, axis=-1), 0.0)  # signed box distance
    return jp.min(jp.where(valid, distance, jp.inf), axis=-1)


def choose(obs: jp.ndarray, env, config: DWAConfig = DWAConfig()) -> dict:
    """The DWA's decision for one observation: every candidate, its arc's clearance, whether
    it is admissible, its score, and the chosen (v, w)."""
    env_config = env.config
    sectors, distance, heading, command = decode(obs, env)
    points, valid = obstacle_points(sectors, env, config.points_per_sector)
    commands = candidates(command, env_config, config)
    poses = arcs(commands, config)
    clearance = arc_clearance(poses, points, valid, config.margin, env.robot)  # (C, K + 1)
    worst = jp.min(clearance[:, 1:], axis=-1)
    admissible = worst >= 0.0
    goal = distance * jp.stack([jp.cos(heading), jp.sin(heading)])
    end = poses[:, -1]
    bearing = jp.arctan2(goal[1] - end[:, 1], goal[0] - end[:, 0]) - end[:, 2]
    bearing = jp.arctan2(jp.sin(bearing), jp.cos(bearing))
    progress = (distance - jp.linalg.norm(goal - end[:, :2], axis=-1)) / (env_config.v_max * config.horizon)
    score = (config.heading_weight * (jp.pi - jp.abs(bearing)) / jp.pi
             + config.progress_weight * progress
             + config.clearance_weight * jp.clip(worst, 0.0, config.clearance_cap) / config.clearance_cap
             + config.speed_weight * commands[:, 0] / env_config.v_max)
    best = jp.where(jp.any(admissible), jp.argmax(jp.where(admissible, score, -jp.inf)), jp.argmax(worst))
    return {"commands": commands, "clearance": clearance, "admissible": admissible, "score": score, "chosen": commands[best], "poses": poses,
            "points": points, "valid": valid}


def make_dwa(env, config: DWAConfig = DWAConfig()):
    """obs (N, obs) -> actions (N, 2): the DWA's command of each observation, as an action."""
    import jax

    cfg = env.config

    def act(obs):
        v, w = jax.vmap(lambda o: choose(o, env, config)["chosen"])(obs).T
        return jp.stack([2.0 * v / cfg.v_max - 1.0, w / cfg.w_max], axis=-1)

    return act


# the weights tried by `tune`
TUNING_GRID = {"heading_weight": (0.3, 1.0), "progress_weight": (1.0, 3.0), "clearance_weight": (0.1, 0.3, 1.0), "speed_weight": (0.0, 0.3)}


def tune(env, seed: int, episodes: int) -> list[tuple[dict, float]]:
    """Success rate of every TUNING_GRID weighting on `episodes` pairs drawn from
    `seed` (not the test seed), best first."""
    import jax

    from irm_nav.evaluation.protocol import run_episodes, summarize

    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    grid = [dict(zip(TUNING_GRID, values)) for values in itertools.product(*TUNING_GRID.values())]
    stacked = {name: jp.array([weights[name] for weights in grid], jp.float32) for name in TUNING_GRID}
    # the weights enter the score only, so every weighting plays in one vmapped program
    played = jax.jit(jax.vmap(lambda w: run_episodes(env, make_dwa(env, DWAConfig(**w)), keys)))(stacked)
    played = jax.device_get(played)
    results = [(weights, summarize(jax.tree.map(lambda x, i=i: x[i], played))["success_rate"]) for i, weights in enumerate(grid)]
    return sorted(results, key=lambda r: -r[1])
