"""`planner`: the shortest path on the map, followed by a cost-to-go tracker.

It sees the map (the walls that stay put during an episode), so it is an upper reference,
not a competitor of the mapless learned policies. Per test episode, on the host: Dijkstra
from the goal over a free-space grid (`irm_nav.evaluation.geodesic`, cells keeping `clearance` from the
walls, moves near walls made dearer by `wall_cost` so that the path keeps to the middle of
doors and corridors) gives every cell's cost to go. In the episode (JAX, vmapped): from the
robot's cell, `lookahead` steps of steepest descent on that field (8 neighbours, never into
an occupied cell, so never through a wall) give the point to steer at; the command turns
toward it (w = turn_gain * heading error) and drives at v_max * max(cos(error), 0)^2, so the
robot turns on the spot before it drives off the path. Near the goal it steers at the goal.
It drives the same robot through the same env and action mapping as the learned policies.

What it does not see: boxes re-placed per episode (random_boxes) and moving obstacles
(dynamic_obstacles) are not on its map, so it drives into them.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np
from jax import numpy as jp

from irm_nav.evaluation.protocol import StatePolicy, TestSet
from irm_nav.evaluation.geodesic import FreeSpaceGrid

# the 8 neighbours of a cell, for the descent
_NEIGHBOURS = np.array([(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)], np.int32)


class PlannerConfig(NamedTuple):
    resolution: float = 0.1  # m, of the planning grid
    clearance: float = 0.3  # m from the walls of a free cell (about the footprint's circumradius)
    wall_cost: float = 2.0  # extra cost of a move next to a wall (see geodesic.FreeSpaceGrid)
    preferred_clearance: float = 0.8  # m from the walls beyond which a move costs its length
    lookahead: int = 6  # descent steps (cells) to the point steered at
    turn_gain: float = 2.0  # w = turn_gain * heading error (rad/s per rad), clipped to w_max
    goal_lookahead: float = 0.6  # m: within this of the goal, steer at the goal itself


def cost_to_go(env, test_set: TestSet, config: PlannerConfig = PlannerConfig()) -> tuple[FreeSpaceGrid, np.ndarray]:
    """The planning grid and each test episode's cost-to-go field (N, H, W) (inf: occupied)."""
    grid = FreeSpaceGrid(env, config.resolution, config.clearance, config.wall_cost, config.preferred_clearance)
    return grid, grid.cost_to_go(test_set.goal, test_set.layout)


def steer(pos, yaw, goal, field, lo, res: float, config: PlannerConfig, env_config) -> jp.ndarray:
    """The action in [-1, 1]^2 that follows `field` (H, W), a cost-to-go grid of cells `res`
    from corner `lo`, from the pose (pos, yaw) toward `goal` (the module docstring's tracker)."""
    shape = np.array(field.shape)
    neighbours = jp.asarray(_NEIGHBOURS)
    cfg = env_config
    cell = jp.clip(jp.floor((pos - lo) / res).astype(jp.int32), 0, shape - 1)

    def descend(cell, _):
        around = jp.clip(cell + neighbours, 0, shape - 1)
        values = field[around[:, 0], around[:, 1]]
        best = jp.argmin(values)
        # the robot's own cell may be occupied (inf) near a wall: any finite neighbour is better
        better = values[best] < field[cell[0], cell[1]]
        return jp.where(better, around[best], cell), None

    cell, _ = jax.lax.scan(descend, cell, None, length=config.lookahead)
    target = lo + (cell.astype(jp.float32) + 0.5) * res
    target = jp.where(jp.linalg.norm(goal - pos) < config.goal_lookahead, goal, target)
    to_target = target - pos
    error = jp.arctan2(jp.sin(jp.arctan2(to_target[1], to_target[0]) - yaw), jp.cos(jp.arctan2(to_target[1], to_target[0]) - yaw))
    w = jp.clip(config.turn_gain * error, -cfg.w_max, cfg.w_max)
    v = cfg.v_max * jp.square(jp.maximum(jp.cos(error), 0.0))
    return jp.stack([2.0 * v / cfg.v_max - 1.0, w / cfg.w_max])


def make_planner(env, test_set: TestSet, config: PlannerConfig = PlannerConfig()) -> tuple[StatePolicy, jp.ndarray]:
    """(policy, context): the context is the test episodes' cost-to-go fields, the policy
    reads the robot's pose and its episode's field."""
    grid, fields = cost_to_go(env, test_set, config)
    lo = jp.asarray(grid.lo, jp.float32)

    def act(states, fields, key):
        del key
        data = states.pipeline_state
        pos, yaw = jax.vmap(env.base_pose)(data)
        one = lambda p, y, g, f: steer(p, y, g, f, lo, grid.resolution, config, env.config)
        return jax.vmap(one)(pos, yaw, jax.vmap(env.goal_position)(data), fields)

    return StatePolicy(act), jp.asarray(np.where(np.isfinite(fields), fields, 1e9), jp.float32)
