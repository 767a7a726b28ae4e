"""Shortest collision-free path lengths between points of a scene, for SPL.

In a maze the shortest path is not the straight line, so it is searched on a grid of the
free space of the robot's centre:

- cells of `resolution` (default 0.05 m, the spacing of the env's safe start grid) tile the
  arena; a cell is free if its centre keeps `clearance` from every static obstacle
  (`NavEnv.static_clearance`). The default clearance is half the robot's footprint width
  (P3DX 0.19 m, TurtleBot3 0.089 m), the narrowest gap the robot passes driving straight. It ignores the room a turn
  needs, so lengths are lower bounds and SPL, which grows with them, errs low.
- each cell links to its 16 neighbours (straight, diagonal and knight moves), a move only
  if every cell its segment crosses is free; scipy's Dijkstra from each goal cell gives the
  lengths. A 16-neighbour path is at most 2.7 % longer than the line it stands for (8
  neighbours: 8.2 %), and where the straight segment between the two points keeps the
  clearance its exact length is used instead.
- only obstacles that stay put during an episode count: the boxes `random_boxes` re-places
  every episode and the obstacles of `dynamic_obstacles` are ignored (lower bounds again).
  In scenes with several wall layouts (`procedural_maze`) each layout gets its own grid,
  built when a pair of that layout first asks for it, and each pair uses its episode's.
- a pair with no path (a point sealed off at this clearance or resolution, or in an
  occupied cell) gets NaN; SPL leaves such episodes out and reports how many it kept.

With `wall_cost` > 0 a move costs more near the walls: its length times the mean of its two
cells' costs, 1 + wall_cost * max(0, preferred_clearance - clearance) / preferred_clearance,
so that the cheapest path keeps to the middle of corridors and doors (the planner's
`cost_to_go` fields; SPL uses the plain lengths, wall_cost = 0).
"""

from __future__ import annotations

import jax
import numpy as np
from jax import numpy as jp
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


# The 8 moves of the 16-neighbourhood up to reversal, each with the cells its segment
# crosses (relative to the cell it starts from), which must be free too.
_MOVES = (
    ((1, 0), ()),
    ((0, 1), ()),
    ((1, 1), ((1, 0), (0, 1))),
    ((1, -1), ((1, 0), (0, -1))),
    ((1, 2), ((0, 1), (1, 1))),
    ((2, 1), ((1, 0), (1, 1))),
    ((1, -2), ((0, -1), (1, -1))),
    ((2, -1), ((1, 0), (1, -1))),
)
_SOURCES_PER_CALL = 128  # Dijkstra sources per call: bounds its (sources, cells) output


class FreeSpaceGrid:
    def __init__(self, env, resolution: float = 0.05, clearance: float | None = None, wall_cost: float = 0.0, preferred_clearance: float = 1.0):
        self.env = env
        self.resolution = resolution
        self.clearance = float(env.robot.footprint_half[1]) if clearance is None else clearance
        self.wall_cost, self.preferred_clearance = wall_cost, preferred_clearance
        # jitted, it compiles once per shape of points; op by op, each of its dozen ops would
        # (the segment checks come in many shapes: most of a CPU sweep's test time)
        self._clearance = jax.jit(env.static_clearance)
        self.lo = np.asarray(env.arena_lo, np.float64)
        self.shape = tuple(int(n) for n in np.ceil((np.asarray(env.arena_hi) - self.lo) / resolution))
        self._centres = self.lo + (np.stack(np.meshgrid(*(np.arange(n) for n in self.shape), indexing="ij"), -1) + 0.5) * resolution
        self._layouts = {}  # layout -> (free cells, graph)

    def cost_to_go(self, goals, layouts=None) -> np.ndarray:
        """(N, *shape) float32: for each goal (N, 2), every cell's path cost to it (the length
        where wall_cost = 0), inf in occupied cells and cells with no path."""
        goals = np.asarray(goals, np.float64)
        layouts = np.zeros(len(goals), int) if layouts is None else np.asarray(layouts, int)
        out = np.full((len(goals), *self.shape), np.inf, np.float32)
        for layout in np.unique(layouts):
            rows = np.flatnonzero(layouts == layout)
            free, graph = self._layout(int(layout))
            cells = self._cell(goals[rows], free)
            for first in range(0, len(rows), _SOURCES_PER_CALL):
                block = slice(first, first + _SOURCES_PER_CALL)
                usable = cells[block] >= 0
                if usable.any():
                    distances = dijkstra(graph, directed=False, indices=cells[block][usable])
                    out[rows[block][usable]] = distances.reshape(-1, *self.shape)
        return out

    def cell_centre(self, index: np.ndarray) -> np.ndarray:
        return self.lo + (np.asarray(index) + 0.5) * self.resolution

    def free(self, layout: int = 0) -> np.ndarray:
        """(H, W) bool: the cells of `layout` that keep the clearance."""
        return self._layout(layout)[0]

    def _layout(self, layout: int):
        """(free cells, move graph) of a layout, built once."""
        if layout not in self._layouts:
            clearance = np.asarray(self._clearance(jp.asarray(self._centres, jp.float32), layout))
            free = clearance >= self.clearance
            cost = 1.0 + self.wall_cost * np.maximum(0.0, self.preferred_clearance - clearance) / self.preferred_clearance
            self._layouts[layout] = free, self._graph(free, cost if self.wall_cost > 0 else None)
        return self._layouts[layout]

    def shortest_paths(self, starts, goals, layouts=None) -> np.ndarray:
        """Lengths (m) of the shortest collision-free paths from starts[i] to goals[i] (N, 2),
        each in its pair's layout (N,) (default: layout 0, the only one of most scenes)."""
        starts, goals = np.asarray(starts, np.float64), np.asarray(goals, np.float64)
        layouts = np.zeros(len(starts), int) if layouts is None else np.asarray(layouts, int)
        lengths = np.full(len(starts), np.nan)
        for layout in np.unique(layouts):
            rows = layouts == layout
            lengths[rows] = self._in_layout(int(layout), starts[rows], goals[rows])
        return lengths

    def _in_layout(self, layout: int, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        free, graph = self._layout(layout)
        lengths = np.full(len(starts), np.nan)
        start_cells, goal_cells = self._cell(starts, free), self._cell(goals, free)
        usable = (start_cells >= 0) & (goal_cells >= 0)
        sources, which = np.unique(goal_cells[usable], return_inverse=True)
        found = np.empty(usable.sum())
        for first in range(0, len(sources), _SOURCES_PER_CALL):
            block = sources[first : first + _SOURCES_PER_CALL]
            distances = dijkstra(graph, directed=False, indices=block)
            rows = (which >= first) & (which < first + len(block))
            found[rows] = distances[which[rows] - first, start_cells[usable][rows]]
        lengths[usable] = np.where(np.isfinite(found), found, np.nan)
        straight = np.linalg.norm(goals - starts, axis=-1)
        return np.where(self._segment_free(starts, goals, layout), straight, np.maximum(lengths, straight))

    def _keeps_clearance(self, points: np.ndarray, layout: int) -> np.ndarray:
        clearance = np.asarray(self._clearance(jp.asarray(points, jp.float32), layout))
        return clearance >= self.clearance

    def _cell(self, points: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Flat index of each point's cell; -1 outside the arena or in an occupied cell."""
        index = np.floor((points - self.lo) / self.resolution).astype(int)
        inside = np.all((index >= 0) & (index < self.shape), axis=-1)
        index = np.clip(index, 0, np.array(self.shape) - 1)
        ok = inside & free[index[:, 0], index[:, 1]]
        return np.where(ok, np.ravel_multi_index(index.T, self.shape), -1)

    def _graph(self, free: np.ndarray, cost: np.ndarray | None = None):
        ids = np.arange(free.size).reshape(self.shape)
        rows, cols, weights = [], [], []
        for (di, dj), crossed in _MOVES:
            ok = free & _shifted(free, di, dj)
            for ci, cj in crossed:
                ok &= _shifted(free, ci, cj)
            src = ids[ok]
            rows.append(src)
            cols.append(src + di * self.shape[1] + dj)
            length = np.full(len(src), np.hypot(di, dj) * self.resolution)
            weights.append(length if cost is None else length * 0.5 * (cost.ravel()[src] + cost.ravel()[src + di * self.shape[1] + dj]))
        n = free.size
        return coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()

    def _segment_free(self, starts: np.ndarray, goals: np.ndarray, layout: int) -> np.ndarray:
        """Whether the straight segment of each pair keeps the clearance (sampled every half cell)."""
        samples = int(np.ceil(np.max(np.linalg.norm(goals - starts, axis=-1), initial=0.0) / (0.5 * self.resolution))) + 1
        t = np.linspace(0.0, 1.0, samples)[None, :, None]
        points = starts[:, None] + t * (goals - starts)[:, None]
        return self._keeps_clearance(points, layout).all(axis=-1)


def _shifted(mask: np.ndarray, di: int, dj: int) -> np.ndarray:
    """out[i, j] = mask[i + di, j + dj], False beyond the edges."""
    out = np.zeros_like(mask)
    h, w = mask.shape
    out[max(0, -di) : h - max(0, di), max(0, -dj) : w - max(0, dj)] = mask[max(0, di) : h - max(0, -di), max(0, dj) : w - max(0, -dj)]
    return out
