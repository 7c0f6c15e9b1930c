"""Arrival-time map T_C to the goal (paper 4.3): |grad T| = 1 / C by fast marching.

C = 1 in water and known obstacles are impassable (masked), so T_C is metres of travel
around the known obstacles. Every node gets a finite value, never NaN:

- known obstacle nodes within `EXTEND_CELLS` of the water continue T_C from it, rising
  inside (one cell a 4-neighbour step). A constant "large" fill there would make the
  bilinear t_c jump by hundreds of metres within one cell of every wall, a ridge that
  traps the MPC in channels a few cells wide; safety near walls is the barrier's job,
  not the objective's. The continuation takes the *largest* neighbour value plus the
  step (a grey dilation), never the smallest: an obstacle node is then above every
  water node around it, so a look-up from either side of a thin wall rises into it and
  T_C never descends through an obstacle to the other side's lower values (the
  smallest-neighbour continuation connected the two sides of walls up to three cells
  thick: the narrow waterway on a 1 m grid fell 58 m across a wall). Along a wall the
  continued values keep the water's slope, so look-ups near walls still see its
  gradient.
- deeper obstacle nodes and free pockets sealed off from the goal get
  `unreachable_value`, larger than every reachable time.

`extend_cells` (default EXTEND_CELLS) sets the continuation's depth; 0 leaves every
known obstacle node at `unreachable_value`, as a plain masked march gives (the paper
defines T_C in the water only; `MPCParams.tc_inside = "masked"`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import skfmm

from planner.world.grid import Grid
from planner.world.interp import bilinear

EXTEND_CELLS = 3
_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)  # 4-neighbours: a step of one cell


@dataclass
class ArrivalTime:
    """T_C on `grid` (metres, finite everywhere)."""

    grid: Grid
    T: np.ndarray
    unreachable_value: float

    def complete(self) -> ArrivalTime:
        """T_C final at every node: this map (a lazy re-march's map is final only where the
        planner reads it, incremental_tc.PartialArrival)."""
        return self

    @cached_property
    def descent(self) -> tuple[np.ndarray, np.ndarray]:
        """(dx, dy) unit vectors of -grad T at the nodes (computed on first use)."""
        gy, gx = np.gradient(self.T, self.grid.res)
        norm = np.hypot(gx, gy)
        norm[norm == 0] = 1.0
        return -gx / norm, -gy / norm

    def descent_at(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors of -grad t_c at points (central differences of the bilinear
        look-up, one cell wide); (0, 0) where the field is flat."""
        e = self.grid.res
        gx = bilinear(self.T, self.grid, x + e, y) - bilinear(self.T, self.grid, x - e, y)
        gy = bilinear(self.T, self.grid, x, y + e) - bilinear(self.T, self.grid, x, y - e)
        norm = np.hypot(gx, gy)
        norm = np.where(norm > 0, norm, 1.0)
        return -gx / norm, -gy / norm


def continue_into(T: np.ndarray, reach: np.ndarray, res: float,
                  cells: int = EXTEND_CELLS) -> np.ndarray:
    """T continued from the `reach` nodes `cells` deep into the others: each new node
    takes the largest value of its 4-neighbours reached so far plus one cell (m), so it
    lies above every reached node next to it (next to a straight wall: the water's value
    plus the distance, slope 1 into it); nodes further in stay inf."""
    from scipy import ndimage  # imported on first use: startup time

    ext = np.where(reach, T, -np.inf)
    done = reach.copy()
    for _ in range(cells):
        grown = ndimage.grey_dilation(ext, footprint=_CROSS, structure=res * _CROSS,
                                      mode="constant", cval=-np.inf)
        new = ~done & np.isfinite(grown)
        ext = np.where(new, grown, ext)
        done |= new
    return np.where(done & ~reach, ext, np.where(reach, T, np.inf))


def goal_phi(grid: Grid, goal: tuple[float, float]) -> tuple[np.ndarray, float]:
    """Signed distance to the goal seed disc, and its radius (two cells: a one-cell
    seed leaves 2.5 % errors along the diagonals near the goal, two cells 0.5 %)."""
    X, Y = grid.mesh()
    r0 = 2 * grid.res
    return np.hypot(X - goal[0], Y - goal[1]) - r0, r0


def arrival_time(
    blocked: np.ndarray,
    grid: Grid,
    goal: tuple[float, float],
    phi_goal: np.ndarray | None = None,
    order: int = 2,
    extend_cells: int = EXTEND_CELLS,
) -> ArrivalTime:
    """Fast-marching arrival time from the goal around the `blocked` nodes (ny, nx),
    continued `extend_cells` deep into the obstacles (0: masked)."""
    if phi_goal is None:
        phi_goal, _ = goal_phi(grid, goal)
    return finish_arrival(march_arrival(blocked, grid, phi_goal, order), blocked, grid, goal,
                          phi_goal, extend_cells=extend_cells)


def march_arrival(blocked: np.ndarray, grid: Grid, phi_goal: np.ndarray, order: int = 2
                  ) -> np.ndarray:
    """The bare march: scikit-fmm's travel time (m) from the goal disc's edge around the
    `blocked` nodes, NaN where it does not reach (blocked nodes, sealed pockets)."""
    try:
        tt = skfmm.travel_time(
            np.ma.MaskedArray(phi_goal, mask=blocked), np.ones(grid.shape), dx=grid.res,
            order=order,
        )
        return np.ma.filled(tt.astype(float), np.nan)
    except ValueError:  # the goal disc is entirely inside known obstacles
        return np.full(grid.shape, np.nan)


def finish_arrival(T: np.ndarray, blocked: np.ndarray, grid: Grid, goal: tuple[float, float],
                   phi_goal: np.ndarray, unreachable: float | None = None,
                   extend_cells: int = EXTEND_CELLS) -> ArrivalTime:
    """T_C from the bare march `T`: exact inside the goal disc, continued `extend_cells`
    deep into the obstacles, `unreachable_value` where the march did not reach (by
    default the largest time plus a margin, 2 (ny + nx) res; `unreachable` given: that
    value)."""
    r0 = 2 * grid.res
    ny, nx = grid.shape
    big = 2.0 * (ny + nx) * grid.res
    # Inside the seed disc the distance to the goal is known exactly (travel_time is
    # unsigned there, which would make the goal a local maximum).
    T = np.where((phi_goal < 0) & ~blocked, phi_goal + r0, T + r0)
    reach = np.isfinite(T)
    if unreachable is None:
        unreachable = (np.max(T[reach]) if reach.any() else 0.0) + big
    if reach.any() and not reach.all():
        T = np.where(reach, T, np.where(blocked, continue_into(T, reach, grid.res,
                                                               extend_cells), unreachable))
        T = np.where(np.isfinite(T), T, unreachable)
    elif not reach.any():
        X, Y = grid.mesh()
        T = unreachable + np.hypot(X - goal[0], Y - goal[1])
    return ArrivalTime(grid, T, float(unreachable))
