"""Bilinear look-up of a node field (MATLAB interp2 'linear'), clamped at the border."""

from __future__ import annotations

import numpy as np

from planner.world.grid import Grid


def bilinear(values: np.ndarray, grid: Grid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Interpolate `values` (ny, nx) at world points (x, y) of any matching shape.

    Points outside the grid take the value at the nearest border point. (The same
    arithmetic as `Lookup`, kept inline: the object costs 10 % of a run's wall time.)
    """
    ny, nx = values.shape
    fx = np.clip((np.asarray(x, float) - grid.x0) / grid.res, 0.0, nx - 1.0)
    fy = np.clip((np.asarray(y, float) - grid.y0) / grid.res, 0.0, ny - 1.0)
    ix = np.minimum(fx.astype(np.intp), nx - 2)
    iy = np.minimum(fy.astype(np.intp), ny - 2)
    wx = fx - ix
    wy = fy - iy
    flat = values.ravel()
    i00 = iy * nx + ix
    v00 = flat[i00]
    v01 = flat[i00 + 1]
    v10 = flat[i00 + nx]
    v11 = flat[i00 + nx + 1]
    return (v00 * (1 - wx) + v01 * wx) * (1 - wy) + (v10 * (1 - wx) + v11 * wx) * wy



class Lookup:
    """Bilinear corner indices and weights for a set of points, reused over fields.

    `Lookup(grid, x, y)(values)` equals `bilinear(values, grid, x, y)`.
    """

    def __init__(self, grid: Grid, x: np.ndarray, y: np.ndarray):
        ny, nx = grid.shape
        fx = np.clip((np.asarray(x, float) - grid.x0) / grid.res, 0.0, nx - 1.0)
        fy = np.clip((np.asarray(y, float) - grid.y0) / grid.res, 0.0, ny - 1.0)
        ix = np.minimum(fx.astype(np.intp), nx - 2)
        iy = np.minimum(fy.astype(np.intp), ny - 2)
        self.wx = fx - ix
        self.wy = fy - iy
        self.i00 = iy * nx + ix
        self.nx = nx

    def __call__(self, values: np.ndarray) -> np.ndarray:
        flat = values.ravel()
        i, nx, wx, wy = self.i00, self.nx, self.wx, self.wy
        v0 = flat[i] * (1 - wx) + flat[i + 1] * wx
        v1 = flat[i + nx] * (1 - wx) + flat[i + nx + 1] * wx
        return v0 * (1 - wy) + v1 * wy
