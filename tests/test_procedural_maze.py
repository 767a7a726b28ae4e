"""procedural_maze: generated mazes connected (BFS over the cells through the wall boxes'
geometry, and one region of free space at the robot's clearance), deterministic per seed,
held-out layouts unseen; every reset, collision and shortest path uses the episode's layout."""

import collections

import jax
import numpy as np
import pytest
from jax import numpy as jp
from mujoco import mjx
from scipy import ndimage

from irm_nav import envs
from irm_nav.envs import maze
from irm_nav.envs.nav_env import PARKED_XY
from irm_nav.evaluation.geodesic import FreeSpaceGrid
from tests.conftest import row

LO, SIZE = np.array([-5.0, -5.0]), 10.0


def rectangle_distance(points: np.ndarray, centres: np.ndarray, yaws: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance (..., boxes) from points (..., 2) to yawed rectangles, computed plainly."""
    c, s = np.cos(yaws), np.sin(yaws)
    d = points[..., None, :] - centres
    local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
    q = np.abs(local) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def wall_boxes(walls: maze.Walls, n: int):
    """The layout's wall rectangles plus the arena's four outer walls."""
    cell = SIZE / n
    centres, yaws = maze.boxes(walls, LO, cell)
    halves = np.tile(maze.box_half(cell), (len(centres), 1))
    outer_c = np.array([[0, 5], [0, -5], [5, 0], [-5, 0]], float)
    outer_h = np.array([[5.05, 0.05], [5.05, 0.05], [0.05, 4.95], [0.05, 4.95]])
    return np.concatenate([centres, outer_c]), np.concatenate([yaws, np.zeros(4)]), np.concatenate([halves, outer_h])


def reachable_cells(walls: maze.Walls, n: int) -> int:
    """BFS over the cells, two neighbours joined where the segment between their centres
    crosses no wall box (read from the boxes, not from `walls`)."""
    centres, yaws, halves = wall_boxes(walls, n)
    cell = SIZE / n
    middle = lambda r, c: LO + (np.array([c, r]) + 0.5) * cell
    seen, queue = {(0, 0)}, collections.deque([(0, 0)])
    while queue:
        r, c = queue.popleft()
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if not (0 <= nr < n and 0 <= nc < n) or (nr, nc) in seen:
                continue
            segment = np.linspace(middle(r, c), middle(nr, nc), 50)
            if (rectangle_distance(segment, centres, yaws, halves) > 0).all():
                seen.add((nr, nc))
                queue.append((nr, nc))
    return len(seen)


@pytest.mark.parametrize("n, loops", [(3, 0.0), (5, 0.0), (5, 0.15), (8, 0.5)])
def test_every_cell_reaches_every_other(n, loops):
    for seed in range(50):
        walls = maze.generate(np.random.default_rng(seed), n, loops)
        assert reachable_cells(walls, n) == n * n, seed
        inner = walls.east.sum() + walls.north.sum()
        if loops == 0:  # a spanning tree: n^2 - 1 openings of the 2 n (n - 1) inner walls
            assert inner == (n - 1) ** 2
        assert inner <= (n - 1) ** 2


def test_free_space_of_each_layout_is_one_region(get_env):
    # at half the robot's width (the clearance of the SPL grid) on a 5 cm grid, by 4-connectivity
    env = get_env("procedural_maze").env
    cell = 0.05
    axis = LO[0] + (np.arange(int(SIZE / cell)) + 0.5) * cell
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1)
    for walls in env.mazes[:20]:
        free = rectangle_distance(grid, *wall_boxes(walls, env.config.maze_cells)).min(axis=-1) >= env.robot.footprint_half[1]
        _, regions = ndimage.label(free)
        assert regions == 1 and free.mean() > 0.6


def test_layouts_are_deterministic_per_seed_and_held_out_ones_unseen():
    args = (5, 0.15)
    first, again, other = maze.draw(3, 0, 40, *args), maze.draw(3, 0, 40, *args), maze.draw(4, 0, 40, *args)
    key = lambda pool: [w.east.tobytes() + w.north.tobytes() for w in pool]
    assert key(first) == key(again) and len(set(key(first))) == 40
    assert not set(key(first)) & set(key(other))
    held_out = maze.draw(3, 1, 20, *args, avoid=tuple(first))
    assert not set(key(held_out)) & set(key(first))
    # the environment's pools are those, and its wall tables do not depend on when it was built
    train = envs.make("procedural_maze", layout_seed=3, train_layouts=40, test_layouts=20)
    test = envs.make("procedural_maze", layout_seed=3, train_layouts=40, test_layouts=20, layouts="test")
    assert key(train.mazes) == key(first) and key(test.mazes) == key(held_out)
    np.testing.assert_array_equal(envs.make("procedural_maze", layout_seed=3, train_layouts=40, test_layouts=20).wall_centres, train.wall_centres)


def test_reset_poses_the_walls_of_its_layout_and_samples_clear_of_them(get_env):
    # (the held-out pool differs only in its tables, checked above; the sweep's test plays it)
    c = get_env("procedural_maze")
    env, cfg = c.env, c.env.config
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(1), 256))
    data = states.pipeline_state
    layout = np.asarray(jax.vmap(env.layout)(data))
    assert layout.min() >= 0 and layout.max() < env.num_layouts == cfg.train_layouts
    assert len(np.unique(layout)) > 100  # of 200, in 256 draws
    np.testing.assert_allclose(np.asarray(data.mocap_pos[:, env._wall_mocap, :2]), env.wall_centres[layout])
    start = np.asarray(jax.vmap(lambda d: env.base_pose(d)[0])(data))
    goal = np.asarray(jax.vmap(env.goal_position)(data))
    for i in range(256):
        boxes = wall_boxes(env.mazes[layout[i]], cfg.maze_cells)
        assert rectangle_distance(start[i], *boxes).min() >= cfg.start_clearance - 1e-4
        assert rectangle_distance(goal[i], *boxes).min() >= cfg.goal_clearance - 1e-4
    # walls the layout does not use are parked
    used = np.array([len(maze.boxes(env.mazes[i], LO, 2.0)[0]) for i in layout])
    parked = np.all(np.asarray(data.mocap_pos[:, env._wall_mocap, :2]) == PARKED_XY, axis=-1).sum(axis=1)
    np.testing.assert_array_equal(used + parked, len(env._wall_mocap))


def test_collisions_follow_the_episode_layout(get_env):
    c = get_env("procedural_maze")
    env = c.env
    states = c.reset_batch(jax.random.split(jax.random.PRNGKey(1), 256))
    layouts = np.asarray(jax.vmap(env.layout)(states.pipeline_state))
    # a wall position one layout has and another lacks, and the robot put across it in both
    walls = [{tuple(np.round(x, 3)) for x in maze.boxes(env.mazes[k], LO, 2.0)[0]} for k in layouts]
    a, b = next((i, j) for i in range(256) for j in range(256) if walls[i] - walls[j])
    spot = np.array(next(iter(walls[a] - walls[b])))
    across = env._initial_qpos(jp.asarray(spot, jp.float32), jp.float32(0.7))
    collides = jax.jit(lambda d: env.in_collision(mjx.kinematics(env.mjx_model, d.replace(qpos=across))))
    assert [bool(collides(row(states.pipeline_state, i))) for i in (a, b)] == [True, False]


def test_shortest_paths_use_the_episode_layout(get_env):
    env = get_env("procedural_maze").env
    grid = FreeSpaceGrid(env)
    # two neighbouring cell centres with a wall between them in layout a and none in layout b
    a = 0
    rows, cols = np.nonzero(env.mazes[a].east)
    r, col = rows[0], cols[0]
    b = next(k for k, other in enumerate(env.mazes) if not other.east[r, col])
    start, goal = LO + (np.array([col, r]) + 0.5) * 2.0, LO + (np.array([col + 1, r]) + 0.5) * 2.0
    open_path, around = grid.shortest_paths(np.stack([start, start]), np.stack([goal, goal]), np.array([b, a]))
    assert open_path == pytest.approx(2.0)  # the straight line
    # around the wall: at least out of the cell past the wall's end and back (a lower bound),
    # at most the BFS route through cell centres (plus the grid's 2.7 %)
    assert around >= 2 * np.hypot(1.0, 1.0)
    assert around <= 1.027 * 2.0 * cell_route(env.mazes[a], (r, col), (r, col + 1)) + 0.1


def cell_route(walls: maze.Walls, start, goal) -> int:
    """Cells stepped through on the shortest route between two cells (BFS over `walls`)."""
    n = walls.east.shape[0]
    depth, queue = {start: 0}, collections.deque([start])
    while queue:
        r, c = queue.popleft()
        steps = [((r, c + 1), c + 1 < n and not walls.east[r, c]), ((r, c - 1), c > 0 and not walls.east[r, c - 1]),
                 ((r + 1, c), r + 1 < n and not walls.north[r, c]), ((r - 1, c), r > 0 and not walls.north[r - 1, c])]
        for cell, open_ in steps:
            if open_ and cell not in depth:
                depth[cell] = depth[(r, c)] + 1
                queue.append(cell)
    return depth[goal]
