"""The field grid and rasterisation of obstacles onto it.

Fields are arrays of shape (ny, nx) sampled at grid *nodes*: node (iy, ix) sits at
world (x0 + ix * res, y0 + iy * res), so row 0 is the bottom of the map (y grows with
the row index) and the nodes include both map borders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.world.geometry import StaticGeometry


def node_shape(width: float, height: float, res: float) -> tuple[int, int]:
    """(ny, nx) of the node grid over a width x height map, both borders included."""
    return int(round(height / res)) + 1, int(round(width / res)) + 1


@dataclass(frozen=True)
class Grid:
    """A node grid: `shape` (ny, nx), spacing `res` metres, lower-left node at (x0, y0)."""

    shape: tuple[int, int]
    res: float
    x0: float = 0.0
    y0: float = 0.0

    @classmethod
    def for_map(cls, width: float, height: float, res: float) -> Grid:
        return cls(node_shape(width, height, res), res)

    @property
    def xs(self) -> np.ndarray:
        return self.x0 + self.res * np.arange(self.shape[1])

    @property
    def ys(self) -> np.ndarray:
        return self.y0 + self.res * np.arange(self.shape[0])

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        return np.meshgrid(self.xs, self.ys)

    def index(self, x: float, y: float) -> tuple[int, int]:
        """Nearest node (iy, ix), clamped to the grid."""
        ix = int(np.clip(round((x - self.x0) / self.res), 0, self.shape[1] - 1))
        iy = int(np.clip(round((y - self.y0) / self.res), 0, self.shape[0] - 1))
        return iy, ix


def _any8(a: np.ndarray, border: bool, reduce) -> np.ndarray:
    """`reduce` (np.logical_or / and) of each node's 3 x 3 neighbourhood, `border`
    beyond the grid (scipy's binary dilation / erosion, without importing scipy)."""
    ny, nx = a.shape
    p = np.pad(a, 1, constant_values=border)
    out = p[1:ny + 1, 1:nx + 1].copy()
    for dy in range(3):
        for dx in range(3):
            reduce(out, p[dy:dy + ny, dx:dx + nx], out=out)
    return out


def near_boundary(occ: np.ndarray) -> np.ndarray:
    """Nodes on either side of an occupancy edge (8-neighbourhood)."""
    occ = np.asarray(occ, bool)
    return _any8(occ, False, np.logical_or) & ~_any8(occ, True, np.logical_and)


@dataclass
class Raster:
    """Occupancy of the true static obstacles on a grid, with exact edge distances.

    `occ` is True at nodes inside (or on) an obstacle. `sd` is the exact signed distance
    (negative inside) at nodes next to an edge and +-inf elsewhere; fast marching seeds
    its zero contour from it, so the field's zero level lies on the true boundary.
    """

    grid: Grid
    occ: np.ndarray
    sd: np.ndarray


def rasterise(geometry: StaticGeometry, grid: Grid) -> Raster:
    X, Y = grid.mesh()
    occ = geometry.contains(X, Y)
    sd = np.where(occ, -np.inf, np.inf)
    band = near_boundary(occ)
    if band.any():
        sd[band] = geometry.signed_distance(X[band], Y[band])
    return Raster(grid, occ, sd)


def seed_phi(occ: np.ndarray, sd: np.ndarray, res: float) -> np.ndarray:
    """Level-set function for fast marching from the boundary of `occ`.

    Uses the exact signed distance where it is known so that scikit-fmm's linear
    interpolation places the zero contour on the true boundary, and +-res elsewhere;
    the sign always follows `occ`.
    """
    phi = np.where(occ, -res, res)
    # Use the exact distance only where its sign agrees with `occ` (a blocked node the
    # sonar has not seen yet counts as water here).
    use = np.isfinite(sd) & ((sd <= 0) == occ)
    if use.any():
        tiny = 1e-6 * res
        val = np.clip(sd[use], -res, res)
        phi[use] = np.where(occ[use], np.minimum(val, -tiny), np.maximum(val, tiny))
    return phi
