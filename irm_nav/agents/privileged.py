"""Privileged training of a mapless policy (`privileged.` on the command line; off by default):
the map is used while training only, through the geodesic distance to the goal, and the
actor still sees only what the robot senses.

Shaping (`privileged.shaping` = k > 0): the reward gains the potential-based term

    F = k * (gamma * phi(s') - phi(s)),   phi(s) = -(geodesic distance from the robot to the goal, m)

with phi = 0 after a terminal step (goal or collision) and gamma the training discount; a
timeout is not terminal (its s' keeps its potential, as the critic bootstraps there). A
potential-based term leaves the optimal policies unchanged (Ng, Harada and Russell 1999)
while it pays each metre of progress along the shortest path at once, detours included,
where the task's own reward pays only at the goal. F is logged as `reward/shaping`; the
evaluation plays the scene's own reward.

The geodesic distances come from a table (`GeodesicTable`) built once per scene from the
shortest paths of irm_nav/evaluation/geodesic.py on a grid of `privileged.resolution`:
every free cell to every free cell, per wall layout; a position's distance is the bilinear
blend of its four surrounding cells' (free ones only), a goal's is its cell's. A cell is free
0.4 cell from the walls (not the robot's half width, as for SPL): at the default 0.25 m the
robot's clearance would close some of the maze's doors on so coarse a grid, while two free
cells side by side still cannot have a wall between them thicker than 0.2 cell. Against the
fine grid's shortest paths (0.05 m, the robot's clearance) the table is within 0.4 m on
static_maze (tests/test_privileged.py). Only a scene
whose obstacles stay put has such a map: scenes with movable obstacles (random_boxes,
dynamic_obstacles) stop with a one-line error.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from brax.envs.base import State, Wrapper
from jax import numpy as jp

from irm_nav.evaluation.baselines.planner import PlannerConfig, steer
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from irm_nav.typed_config import ConfigError, require


@dataclasses.dataclass(frozen=True)
class PrivilegedConfig:
    """What training may use of the map (`privileged.`); docs/TRAINING.md."""

    shaping: float = 0.0  # k: reward k * (gamma phi(s') - phi(s)), phi = -geodesic distance to the goal (m); 0: off
    teacher: float = 0.0  # the planner as a teacher: weight of its imitation in the actor's loss (TD3+BC form); 0: off
    teacher_steps: int = 200_000  # env steps over which the teacher's weight decays linearly to 0 (RL alone after)
    resolution: float = 0.25  # m, the cells of the geodesic table
    table_mb: float = 1024.0  # the largest geodesic table (all layouts) built, in MB

    def check(self) -> None:
        require(self.shaping >= 0, f"shaping must be >= 0 (0: off), got {self.shaping}")
        require(self.teacher >= 0, f"teacher must be >= 0 (0: off), got {self.teacher}")
        require(self.teacher_steps >= 1, f"teacher_steps must be >= 1, got {self.teacher_steps}")
        require(self.resolution > 0, f"resolution must be > 0 (m), got {self.resolution}")
        require(self.table_mb > 0, f"table_mb must be > 0, got {self.table_mb}")


def require_map(env, option: str) -> None:
    if not env.has_map:
        raise ConfigError(f"{option} needs a map, but scene {env.config.mjcf!r} moves its obstacles between or during episodes; "
                          "use a scene whose obstacles stay put (static_maze, trap_probe, procedural_maze, empty)")


def require_size(what: str, shape: str, megabytes: float, table_mb: float) -> None:
    """Stops with one line when a table of the scene's `what` (`shape` in words) would pass privileged.table_mb."""
    if megabytes > table_mb:
        raise ConfigError(f"{what} ({shape}) takes {megabytes:.0f} MB > privileged.table_mb={table_mb:g}; choose a coarser privileged.resolution")


def cell_of(point: jp.ndarray, lo: jp.ndarray, resolution: float, shape) -> jp.ndarray:
    """The (row, column) of the grid cell holding `point`, clipped into the grid."""
    return jp.clip(jp.floor((point - lo) / resolution).astype(jp.int32), 0, jp.array(shape) - 1)


class GeodesicTable:
    """Shortest-path distances (m) between the free cells of a scene, per layout, on the device."""

    def __init__(self, env, resolution: float, table_mb: float = 1024.0, clearance: float | None = None, wall_cost: float = 0.0,
                 preferred_clearance: float = 1.0):
        name = env.config.mjcf
        require_map(env, "privileged.shaping")
        grid = FreeSpaceGrid(env, resolution, 0.4 * resolution if clearance is None else clearance, wall_cost, preferred_clearance)
        cells = int(np.prod(grid.shape))
        require_size(f"privileged.resolution={resolution}: the geodesic table of {name!r}", f"{env.num_layouts} layouts x {cells}^2 cells",
                     env.num_layouts * cells * cells * 2 / 2**20, table_mb)  # float16: 2 cm at 40 m
        centres = grid.cell_centre(np.stack(np.unravel_index(np.arange(cells), grid.shape), -1))
        rows = [grid.cost_to_go(centres, np.full(cells, layout)).reshape(cells, cells).astype(np.float16) for layout in range(env.num_layouts)]
        self.table = jp.asarray(np.stack(rows))  # (layouts, goal cell, cell) in m, inf where occupied or cut off
        self.lo, self.resolution, self.shape = jp.asarray(grid.lo, jp.float32), resolution, grid.shape

    def distance(self, position: jp.ndarray, goal: jp.ndarray, layout) -> jp.ndarray:
        """The geodesic distance (m) from `position` (2,) to `goal` (2,) in `layout`; the
        straight line where no free cell around the position reaches the goal's."""
        clip = lambda i, n: jp.clip(i, 0, n - 1)
        g = cell_of(goal, self.lo, self.resolution, self.shape)
        row = self.table[layout, g[0] * self.shape[1] + g[1]].astype(jp.float32)
        u = (position - self.lo) / self.resolution - 0.5  # in units of cells, from the first cell's centre
        i0 = jp.floor(u).astype(jp.int32)
        t = u - i0
        total = weights = jp.zeros(())
        for di in (0, 1):
            for dj in (0, 1):
                i, j = i0[0] + di, i0[1] + dj
                inside = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
                d = row[clip(i, self.shape[0]) * self.shape[1] + clip(j, self.shape[1])]
                w = jp.where(inside & jp.isfinite(d), (t[0] if di else 1 - t[0]) * (t[1] if dj else 1 - t[1]), 0.0)
                total, weights = total + w * jp.where(jp.isfinite(d), d, 0.0), weights + w
        straight = jp.linalg.norm(goal - position)
        return jp.where(weights > 1e-6, total / jp.maximum(weights, 1e-6), straight)


class Teacher:
    """The map's driver, for distillation into the lidar actor: the planner
    (irm_nav/evaluation/baselines/planner.py, its grid, clearance and tracker) with a
    cost-to-go field for every goal, so that it acts in any training episode on the device.
    Goals are keyed by cells of `goal_resolution`: each such cell's field leads to the free
    planner cell nearest its centre (within 0.7 cell: a goal keeps its clearance, so its own
    planner cell is free), and within `goal_lookahead` of the goal the tracker steers at
    the goal itself."""

    def __init__(self, env, goal_resolution: float, table_mb: float, config: PlannerConfig = PlannerConfig()):
        self.env, self.config = env, config
        require_map(env, "privileged.teacher")
        grid = FreeSpaceGrid(env, config.resolution, config.clearance, config.wall_cost, config.preferred_clearance)
        coarse = tuple(int(n) for n in np.ceil((np.asarray(env.arena_hi) - grid.lo) / goal_resolution))
        require_size(f"privileged.teacher: the planner's fields of {env.config.mjcf!r}", f"{env.num_layouts} layouts x {np.prod(coarse)} goal cells x "
                     f"{np.prod(grid.shape)} cells", env.num_layouts * int(np.prod(coarse)) * int(np.prod(grid.shape)) * 2 / 2**20, table_mb)
        centres = grid.lo + (np.stack(np.unravel_index(np.arange(int(np.prod(coarse))), coarse), -1) + 0.5) * goal_resolution
        fine = grid.cell_centre(np.stack(np.unravel_index(np.arange(int(np.prod(grid.shape))), grid.shape), -1))
        tables = []
        for layout in range(env.num_layouts):
            free = grid.free(layout).ravel()
            # each goal cell's source: the free planner cell nearest its centre (none: the cell stays inf)
            gap = np.linalg.norm(centres[:, None, :] - fine[None, free, :], axis=-1)
            nearest = np.argmin(gap, axis=1)
            source = fine[free][nearest]
            usable = gap[np.arange(len(centres)), nearest] <= 0.7 * goal_resolution
            fields = np.full((len(centres), *grid.shape), np.inf, np.float16)
            fields[usable] = grid.cost_to_go(source[usable], np.full(int(usable.sum()), layout)).astype(np.float16)
            tables.append(fields)
        self.fields = jp.asarray(np.stack(tables))  # (layouts, goal cell, H, W)
        self.lo, self.resolution, self.goal_resolution, self.coarse = jp.asarray(grid.lo, jp.float32), grid.resolution, goal_resolution, coarse

    def act(self, data) -> jp.ndarray:
        """The teacher's action in [-1, 1]^2 at one state's `pipeline_state`."""
        pos, yaw = self.env.base_pose(data)
        goal = self.env.goal_position(data)
        g = cell_of(goal, self.lo, self.goal_resolution, self.coarse)
        field = self.fields[self.env.layout(data), g[0] * self.coarse[1] + g[1]].astype(jp.float32)
        return steer(pos, yaw, goal, field, self.lo, self.resolution, self.config, self.env.config)


class Shaped(Wrapper):
    """`env` with the potential-based shaping term in its reward (module docstring)."""

    def __init__(self, env, table: GeodesicTable, coef: float, discount: float):
        super().__init__(env)
        self.geodesic, self.coef, self.discount = table, coef, discount

    def potential(self, data) -> jp.ndarray:
        return -self.geodesic.distance(self.env.base_pose(data)[0], self.env.goal_position(data), self.env.layout(data))

    def reset(self, rng, pair=None) -> State:
        state = self.env.reset(rng) if pair is None else self.env.reset(rng, pair)
        return state.replace(metrics={**state.metrics, "reward/shaping": jp.zeros(())})

    def step(self, state: State, action) -> State:
        before = self.potential(state.pipeline_state)
        state = self.env.step(state, action)
        going_on = 1.0 - state.done * (1.0 - state.info["truncation"])
        term = self.coef * (self.discount * going_on * self.potential(state.pipeline_state) - before)
        return state.replace(reward=state.reward + term, metrics={**state.metrics, "reward/shaping": term})


def training_env(env, config):
    """The env an agent trains in: `env` with the shaping term where `config.privileged.shaping` > 0."""
    p = config.privileged
    if p.shaping <= 0:
        return env
    return Shaped(env, GeodesicTable(env, p.resolution, p.table_mb), p.shaping, float(config.discount))


def teacher(env, config) -> Teacher | None:
    """The teacher of `config.privileged.teacher` > 0 in `env`, else None."""
    p = config.privileged
    return Teacher(env, p.resolution, p.table_mb) if p.teacher > 0 else None
