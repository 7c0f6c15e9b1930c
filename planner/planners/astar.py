"""A*: 8-connected grid search on the known map with the octile heuristic (paper
section 6, method page section 5), a geometric path followed at u_max.

Nodes are the field grid's nodes; a straight move costs `res`, a diagonal `res * sqrt 2`,
no corner cutting. The octile distance is admissible and consistent on this graph, so
the first time the goal is popped its cost is the optimal octile length (`raw_length`).
With `smooth` (default) the grid path is then shortened by line-of-sight shortcuts.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from planner.planners.base import register, typed_params
from planner.planners.geometric import (
    MOVES,
    SQRT2,
    GeometricPlanner,
    PathParams,
    nearest_free,
    nodes_to_xy,
)
from planner.sensing.sonar import KnownMap
from planner.world.grid import Grid


def astar(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
          ) -> tuple[list[tuple[int, int]], float] | None:
    """Octile A* on the node grid `occ` (True = blocked) between nodes (iy, ix).

    Returns (nodes from start to goal, length in cells), or None if unreachable.
    Ties are broken by insertion order, so the result is deterministic.
    """
    ny, nx = occ.shape
    free = (~occ).ravel().tolist()
    s, g = start[0] * nx + start[1], goal[0] * nx + goal[1]
    gy, gx = goal

    def octile(i: int) -> float:
        dy, dx = abs(i // nx - gy), abs(i % nx - gx)
        return (dx + dy) + (SQRT2 - 2.0) * min(dx, dy)

    cost = {s: 0.0}
    parent = {s: -1}
    closed = set()
    heap = [(octile(s), 0, s)]
    tie = 1
    while heap:
        _, _, i = heapq.heappop(heap)
        if i in closed:
            continue
        if i == g:
            break
        closed.add(i)
        iy, ix = divmod(i, nx)
        ci = cost[i]
        for diy, dix, step in MOVES:
            jy, jx = iy + diy, ix + dix
            if not (0 <= jy < ny and 0 <= jx < nx):
                continue
            j = jy * nx + jx
            if not free[j]:
                continue
            if diy and dix and not (free[iy * nx + jx] and free[jy * nx + ix]):
                continue  # no corner cutting
            cj = ci + step
            if cj < cost.get(j, math.inf) - 1e-12:
                cost[j] = cj
                parent[j] = i
                heapq.heappush(heap, (cj + octile(j), tie, j))
                tie += 1
    if g not in cost:
        return None
    nodes = []
    i = g
    while i != -1:
        nodes.append(divmod(i, nx))
        i = parent[i]
    return nodes[::-1], cost[g]


@typed_params
class AStarParams(PathParams):
    """Parameters of A*: the shared path-following ones."""


@register
class AStarPlanner(GeometricPlanner):
    """A* on the known map, replanned when the sonar blocks the rest of the path."""

    name = "astar"
    Params = AStarParams

    def plan(self, known: KnownMap, x: float, y: float) -> np.ndarray | None:
        return grid_plan(self, known.occ, self.grid, x, y)


def grid_plan(pl: GeometricPlanner, occ: np.ndarray, grid: Grid, x: float, y: float
              ) -> np.ndarray | None:
    gx, gy = pl.world.goal
    a, b = nearest_free(occ, grid, x, y), nearest_free(occ, grid, gx, gy)
    if a is None or b is None:
        return None
    found = astar(occ, a, b)
    if found is None:
        return None
    nodes, cells = found
    pl.raw_length = cells * grid.res
    return np.vstack([nodes_to_xy(nodes, grid), [[gx, gy]]])
