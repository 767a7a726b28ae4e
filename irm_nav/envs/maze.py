"""Grid mazes drawn from a seed (numpy, when procedural_maze's scene is built).

A maze is a square grid of n x n cells. A random spanning tree of the grid (depth-first
search that knocks down the wall to a random unvisited neighbour, backtracking when there is
none) joins every cell to every other by exactly one route; then each inner wall still
standing is removed with probability `loops`, which opens extra routes (fewer dead ends)
and can never close one. The outer boundary is the arena's own walls. A spanning tree keeps
(n - 1)^2 of the 2 n (n - 1) inner walls, so no layout needs more wall boxes than that.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

WALL_THICKNESS = 0.1  # m, as the arena's walls


class Walls(NamedTuple):
    east: np.ndarray  # (n, n - 1) bool: a wall between cell (row, col) and (row, col + 1)
    north: np.ndarray  # (n - 1, n) bool: a wall between cell (row, col) and (row + 1, col)


def generate(rng: np.random.Generator, n: int, loops: float) -> Walls:
    east, north = np.ones((n, n - 1), bool), np.ones((n - 1, n), bool)
    visited = np.zeros((n, n), bool)
    start = (int(rng.integers(n)), int(rng.integers(n)))
    visited[start] = True
    stack = [start]
    while stack:
        r, c = stack[-1]
        options = [(r + dr, c + dc) for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)) if 0 <= r + dr < n and 0 <= c + dc < n and not visited[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        if nr == r:
            east[r, min(c, nc)] = False
        else:
            north[min(r, nr), c] = False
        visited[nr, nc] = True
        stack.append((nr, nc))
    return Walls(east & (rng.random(east.shape) >= loops), north & (rng.random(north.shape) >= loops))


def draw(seed: int, pool: int, count: int, n: int, loops: float, avoid: tuple[Walls, ...] = ()) -> list[Walls]:
    """`count` distinct layouts of pool `pool` (0: training, 1: held out), none equal to a
    layout in `avoid`. Layout i is drawn from the seed sequence (seed, pool, i), so a pool
    depends on its own seed and size only (and on `avoid` where a draw repeats one of it)."""
    seen = {_key(w) for w in avoid}
    out = []
    for i in range(100 * count + 100):
        if len(out) == count:
            return out
        walls = generate(np.random.default_rng((seed, pool, i)), n, loops)
        if _key(walls) not in seen:
            seen.add(_key(walls))
            out.append(walls)
    raise ValueError(f"could not draw {count} distinct {n} x {n} mazes: there are too few of them")


def boxes(walls: Walls, lo: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres (W, 2) and yaws (W,) of the wall boxes of a layout. Every box is one cell long
    plus a wall's thickness, so walls meeting at a grid corner close it; yaw 0 runs along x."""
    rows, cols = np.nonzero(walls.east)
    east = np.stack([lo[0] + (cols + 1) * cell, lo[1] + (rows + 0.5) * cell], axis=-1)
    rows, cols = np.nonzero(walls.north)
    north = np.stack([lo[0] + (cols + 0.5) * cell, lo[1] + (rows + 1) * cell], axis=-1)
    yaw = np.concatenate([np.full(len(east), 0.5 * np.pi), np.zeros(len(north))])
    return np.concatenate([east, north]).reshape(-1, 2), yaw


def box_half(cell: float) -> np.ndarray:
    """Half extents (x, y) of a wall box at yaw 0."""
    return np.array([0.5 * (cell + WALL_THICKNESS), 0.5 * WALL_THICKNESS])


def _key(walls: Walls) -> bytes:
    return walls.east.tobytes() + walls.north.tobytes()
