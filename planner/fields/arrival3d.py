"""The arrival-time map T_C of a 3D world (paper 4.3 on the 3D grid, issue 22):
|grad T| = 1 in the water from the goal's seed ball, the known obstacles (the seabed,
the surface, the prisms the sonar has seen) impassable, by scikit-fmm's N-D
travel_time with a spacing per axis; finished as in 2D (arrival_time.py): exact inside
the seed ball, continued EXTEND_CELLS_3D into the obstacles (planner/fields/_fmm_finish3d.py
gives the rule), `unreachable_value` beyond. `IncrementalArrival3D`
(planner/fields/incremental3d.py) updates it after a scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import skfmm

from planner.world.grid3d import Grid3D, trilinear

EXTEND_CELLS_3D = 2
"""Face-steps T_C is continued into the obstacles in 3D: the 2D map's 3 (arrival_time.
EXTEND_CELLS) needs a 63-node ball per node in 3D where 2 needs 25, and the look-ups
(trilinear, the heading cure's one cell) read at most one cell into an obstacle; the
largest-neighbour rule keeps a wall of up to 4 cells above the water on both sides."""
READ_MARGIN_3D = EXTEND_CELLS_3D + 2  # the read set's cells beyond the horizon's reach


def seed_radius(grid: Grid3D) -> float:
    """The goal's seed ball: two cells of the larger spacing (arrival_time.goal_phi's)."""
    return 2 * max(grid.res, grid.dz)


def goal_phi3d(grid: Grid3D, goal: tuple[float, float, float]) -> np.ndarray:
    """Signed distance to the goal's seed ball."""
    X, Y, Z = grid.mesh()
    return np.sqrt((X - goal[0]) ** 2 + (Y - goal[1]) ** 2 + (Z - goal[2]) ** 2) \
        - seed_radius(grid)


def margin(grid: Grid3D) -> float:
    """finish_arrival's margin above the largest time, in 3D."""
    nz, ny, nx = grid.shape
    return 2.0 * ((ny + nx) * grid.res + nz * grid.dz)


def unreachable_bound(grid: Grid3D) -> float:
    """A lazy map's unreachable value: no unit-speed time exceeds the face-step path
    through every node at the larger spacing, plus the margin."""
    return grid.size * max(grid.res, grid.dz) + margin(grid)


@dataclass
class Arrival3D:
    """T_C on a 3D grid (m, finite everywhere)."""

    grid: Grid3D
    T: np.ndarray
    unreachable_value: float

    def complete(self) -> Arrival3D:
        return self

    def at(self, x, y, z) -> np.ndarray:
        return trilinear(self.T, self.grid, x, y, z)

    def descent_at(self, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors of -grad t_c at points (central differences of the trilinear
        look-up, one cell wide per axis); 0 where the field is flat."""
        e, ez = self.grid.res, self.grid.dz
        gx = (self.at(x + e, y, z) - self.at(x - e, y, z)) / e
        gy = (self.at(x, y + e, z) - self.at(x, y - e, z)) / e
        gz = (self.at(x, y, z + ez) - self.at(x, y, z - ez)) / ez
        norm = np.sqrt(gx * gx + gy * gy + gz * gz)
        norm = np.where(norm > 0, norm, 1.0)
        return -gx / norm, -gy / norm, -gz / norm


def march_arrival3d(blocked: np.ndarray, grid: Grid3D, phi_goal: np.ndarray,
                    order: int = 2) -> np.ndarray:
    """The bare march (m from the seed ball's edge), +inf where it does not reach."""
    try:
        tt = skfmm.travel_time(np.ma.MaskedArray(phi_goal, mask=blocked),
                               np.ones(grid.shape), dx=grid.spacing, order=order)
        return np.ma.filled(tt.astype(float), np.inf)
    except ValueError:  # the seed ball lies entirely inside known obstacles
        return np.full(grid.shape, np.inf)


def finish3d(T: np.ndarray, blocked: np.ndarray, grid: Grid3D, phi_goal: np.ndarray,
             unreachable: float | None = None) -> Arrival3D:
    """T_C from the bare march T (+inf where not reached): the largest time plus the
    margin where unreached, unless `unreachable` is given."""
    from planner.fields import _fmm_finish3d

    flat = np.ascontiguousarray(T, float).ravel()
    if unreachable is None:
        unreachable = _fmm_finish3d.finite_max(flat) + seed_radius(grid) + margin(grid)
    out = np.empty(flat.size)
    nz, ny, nx = grid.shape
    _fmm_finish3d.finish_all(flat, np.ascontiguousarray(blocked).ravel(),
                             np.ascontiguousarray(phi_goal, float).ravel(), nz, ny, nx,
                             grid.dz, grid.res, seed_radius(grid), EXTEND_CELLS_3D,
                             float(unreachable), out)
    return Arrival3D(grid, out.reshape(grid.shape), float(unreachable))


def arrival_time3d(blocked: np.ndarray, grid: Grid3D, goal: tuple[float, float, float],
                   phi_goal: np.ndarray | None = None, order: int = 2) -> Arrival3D:
    """Fast-marching arrival time from the goal around the `blocked` nodes (nz, ny, nx)."""
    if phi_goal is None:
        phi_goal = goal_phi3d(grid, goal)
    return finish3d(march_arrival3d(blocked, grid, phi_goal, order), blocked, grid,
                    phi_goal)


def read_box(grid: Grid3D, x: float, y: float, z: float, reach: float, margin_cells: int
             ) -> np.ndarray:
    """The nodes a step can read around (x, y, z): within `reach` metres plus
    `margin_cells` cells per axis, clamped, never empty (iz0, iz1, iy0, iy1, ix0, ix1)."""
    nz, ny, nx = grid.shape
    out = []
    for v, o, sp, n in ((z, grid.z0, grid.dz, nz), (y, grid.y0, grid.res, ny),
                        (x, grid.x0, grid.res, nx)):
        c = int(math.ceil(reach / sp)) + margin_cells
        f = min(max((v - o) / sp, 0.0), n - 1.0)
        out += [max(0, math.floor(f) - c), min(n - 1, math.ceil(f) + c)]
    return np.array(out, np.int64)
