"""`procedural_maze`: grid mazes drawn from a seed, a new layout every episode.

An MJX model has one set of geoms for all environments, so the layouts share a pool of
(maze_cells - 1)^2 wall boxes, the most a maze needs (`irm_nav.envs.maze`). The boxes are mocap
bodies added to the scene in code; each layout is a table of their poses, and walls a layout
does not use wait at `PARKED_XY`, out of the world. The two pools of layouts are drawn with
numpy when the environment is built, from `layout_seed`: `train_layouts` for training and
`test_layouts` held out (none equal to a training layout). `layouts` chooses the pool an
episode draws from, so evaluation on `layouts="test"` measures generalisation to unseen mazes.

At reset the layout index goes to `userdata` and the layout's wall poses to `mocap_pos`;
the walls do not move during an episode. The lidar reads them from `mjx.Data` (they are not
welded to the world), the footprint test reads them from `mjx.Data` like every obstacle,
and start / goal sampling, its fallback points and the shortest paths of SPL use the
episode's layout through `static_clearance(points, layout)`.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Literal

import jax
import mujoco
import numpy as np
from jax import numpy as jp

from irm_nav.envs import geometry
from irm_nav.envs import maze
from irm_nav.typed_config import require
from irm_nav.envs.nav_env import PARKED_XY, NavConfig, NavEnv, yaw_quat

_WALL_HEIGHT = 0.5  # m, as the arena's walls


@dataclasses.dataclass(frozen=True)
class ProceduralMazeConfig(NavConfig):
    mjcf: str = "procedural_maze"
    maze_cells: int = 5  # cells per side of the square grid over the arena (2 m cells in 10 m)
    maze_loops: float = 0.15  # chance that each inner wall the spanning tree leaves is removed, opening loops
    layout_seed: int = 0  # seed of both pools of layouts
    train_layouts: int = 200  # layouts in the training pool
    test_layouts: int = 50  # held-out layouts, none equal to a training one
    layouts: Literal["train", "test"] = "train"  # the pool episodes draw their layout from

    def check(self) -> None:
        super().check()
        require(self.maze_cells >= 2, f"maze_cells must be >= 2, got {self.maze_cells}")
        require(0 <= self.maze_loops <= 1, f"maze_loops must be in [0, 1], got {self.maze_loops}")
        for name in ("train_layouts", "test_layouts"):
            require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")


def default_config() -> ProceduralMazeConfig:
    return ProceduralMazeConfig()


class ProceduralMaze(NavEnv):
    """A pool of mocap wall boxes posed per episode from the layout it draws."""

    def __init__(self, config: ProceduralMazeConfig):
        draw = functools.partial(maze.draw, config.layout_seed, n=config.maze_cells, loops=config.maze_loops)
        train = draw(0, config.train_layouts)
        self.mazes = train if config.layouts == "train" else draw(1, config.test_layouts, avoid=tuple(train))  # one per layout
        self.num_layouts = len(self.mazes)
        super().__init__(config)
        m = self.mj_model
        self._wall_mocap = np.array([m.body_mocapid[m.body(f"maze_wall{k}").id] for k in range(self._pool)])

    def edit_spec(self, spec: mujoco.MjSpec) -> None:
        """Adds the pool of wall boxes, posed as layout 0 (the plain MuJoCo model shows it)."""
        cfg = self.config
        bounds = np.asarray(spec.numeric("arena_bounds").data)
        lo, hi = bounds[:2], bounds[2:]
        require(np.allclose(hi - lo, hi[0] - lo[0]), f"procedural_maze needs a square arena, got bounds {bounds.tolist()}")
        self._cell = float(hi[0] - lo[0]) / cfg.maze_cells
        corridor, needed = self._cell - maze.WALL_THICKNESS, 2 * max(cfg.start_clearance, cfg.goal_clearance) + 0.1
        require(corridor >= needed, f"maze_cells={cfg.maze_cells} leaves {corridor:.2f} m corridors; start and goal clearances need {needed:.2f} m")
        self._pool = (cfg.maze_cells - 1) ** 2
        centres = np.tile(np.asarray(PARKED_XY), (self.num_layouts, self._pool, 1))
        yaws = np.zeros((self.num_layouts, self._pool))
        for i, walls in enumerate(self.mazes):
            xy, yaw = maze.boxes(walls, lo, self._cell)
            centres[i, : len(xy)], yaws[i, : len(xy)] = xy, yaw
        self.wall_centres, self.wall_yaws = centres.astype(np.float32), yaws.astype(np.float32)  # (layouts, pool, ...)
        c, s = np.cos(self.wall_yaws), np.sin(self.wall_yaws)
        self._wall_rotations = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # columns: the boxes' axes
        half = maze.box_half(self._cell)
        for k in range(self._pool):
            body = spec.worldbody.add_body(name=f"maze_wall{k}", mocap=True, pos=[*centres[0, k], 0.5 * _WALL_HEIGHT], quat=np.asarray(yaw_quat(yaws[0, k])))
            body.add_geom(name=f"maze_wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[*half, 0.5 * _WALL_HEIGHT], group=0, contype=0, conaffinity=0, material="wall")

    @functools.cached_property
    def _wall_obstacles(self) -> geometry.Obstacles:
        """The pool's entries of `obstacles` (numpy, so it may be read while tracing)."""
        ids = [self.mj_model.geom(f"maze_wall{k}").id for k in range(self._pool)]
        rows = np.array([np.flatnonzero(self.obstacles.geom_ids == g)[0] for g in ids])
        return geometry.Obstacles(*(x[rows] for x in self.obstacles))

    def draw_layout(self, rng):
        k_layout, rng = jax.random.split(rng)
        return jax.random.randint(k_layout, (), 0, self.num_layouts), rng

    def static_clearance(self, points, layout=0):
        frames = jp.asarray(self.wall_centres)[layout], jp.asarray(self._wall_rotations)[layout]
        walls = geometry.point_clearance(points, self._wall_obstacles, *frames)
        return jp.minimum(super().static_clearance(points), walls)

    def place_movable(self, rng, start, goal, data):
        del rng, start, goal
        layout = self.layout(data)
        mocap_pos = data.mocap_pos.at[self._wall_mocap, :2].set(jp.asarray(self.wall_centres)[layout])
        return data.replace(mocap_pos=mocap_pos, mocap_quat=data.mocap_quat.at[self._wall_mocap].set(yaw_quat(jp.asarray(self.wall_yaws)[layout])))
