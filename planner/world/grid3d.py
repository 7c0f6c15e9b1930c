"""The 3D node grid of a world with depth (`map.depth`) and its trilinear look-up.

Fields are arrays of shape (nz, ny, nx): node (iz, iy, ix) sits at world
(x0 + ix res, y0 + iy res, z0 + iz dz), so layer 0 is the grid's bottom
(`map.depth.bottom`) and the last layer the surface (`map.depth.top`); the horizontal
spacing `res` is `map.resolution`, the vertical `dz` is `map.depth.resolution`. The
horizontal layers are the 2D `Grid` (`plane`), so a 2D field and a layer of a 3D field
index alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.world.grid import Grid, node_shape


@dataclass(frozen=True)
class Grid3D:
    """A node grid: `shape` (nz, ny, nx), horizontal spacing `res`, vertical `dz` (m),
    lower-left-bottom node at (x0, y0, z0)."""

    shape: tuple[int, int, int]
    res: float
    dz: float
    x0: float = 0.0
    y0: float = 0.0
    z0: float = 0.0

    @classmethod
    def for_map(cls, width: float, height: float, res: float, bottom: float, top: float,
                dz: float) -> Grid3D:
        ny, nx = node_shape(width, height, res)
        nz = int(round((top - bottom) / dz)) + 1
        return cls((nz, ny, nx), res, dz, 0.0, 0.0, bottom)

    @property
    def plane(self) -> Grid:
        """The horizontal grid of every layer."""
        return Grid(self.shape[1:], self.res, self.x0, self.y0)

    @property
    def spacing(self) -> tuple[float, float, float]:
        """(dz, res, res): the node spacing along the array's axes (scikit-fmm's dx)."""
        return self.dz, self.res, self.res

    @property
    def size(self) -> int:
        nz, ny, nx = self.shape
        return nz * ny * nx

    @property
    def top(self) -> float:
        return self.z0 + (self.shape[0] - 1) * self.dz

    @property
    def xs(self) -> np.ndarray:
        return self.x0 + self.res * np.arange(self.shape[2])

    @property
    def ys(self) -> np.ndarray:
        return self.y0 + self.res * np.arange(self.shape[1])

    @property
    def zs(self) -> np.ndarray:
        return self.z0 + self.dz * np.arange(self.shape[0])

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, Y, Z) of every node, each (nz, ny, nx)."""
        Z, Y, X = np.meshgrid(self.zs, self.ys, self.xs, indexing="ij")
        return X, Y, Z

    def index(self, x: float, y: float, z: float) -> tuple[int, int, int]:
        """Nearest node (iz, iy, ix), clamped to the grid."""
        nz, ny, nx = self.shape
        ix = int(np.clip(round((x - self.x0) / self.res), 0, nx - 1))
        iy = int(np.clip(round((y - self.y0) / self.res), 0, ny - 1))
        iz = int(np.clip(round((z - self.z0) / self.dz), 0, nz - 1))
        return iz, iy, ix

    def layer(self, z: float) -> int:
        """The layer nearest height z, clamped."""
        return self.index(self.x0, self.y0, z)[0]


def trilinear(values: np.ndarray, grid: Grid3D, x, y, z) -> np.ndarray:
    """Interpolate `values` (nz, ny, nx) at world points (x, y, z) of any matching shape,
    clamped at the border (the 3D kernels' arithmetic: x first, then y, then z)."""
    nz, ny, nx = values.shape
    fx = np.clip((np.asarray(x, float) - grid.x0) / grid.res, 0.0, nx - 1.0)
    fy = np.clip((np.asarray(y, float) - grid.y0) / grid.res, 0.0, ny - 1.0)
    fz = np.clip((np.asarray(z, float) - grid.z0) / grid.dz, 0.0, nz - 1.0)
    ix = np.minimum(fx.astype(np.intp), nx - 2)
    iy = np.minimum(fy.astype(np.intp), ny - 2)
    iz = np.minimum(fz.astype(np.intp), nz - 2)
    wx, wy, wz = fx - ix, fy - iy, fz - iz
    flat = values.ravel()
    i = (iz * ny + iy) * nx + ix
    s = ny * nx

    def plane(j):
        v0 = flat[j] * (1 - wx) + flat[j + 1] * wx
        v1 = flat[j + nx] * (1 - wx) + flat[j + nx + 1] * wx
        return v0 * (1 - wy) + v1 * wy

    return plane(i) * (1 - wz) + plane(i + s) * wz


def near_boundary3d(occ: np.ndarray) -> np.ndarray:
    """Nodes on either side of an occupancy edge (6-neighbourhood: the march's axes)."""
    occ = np.asarray(occ, bool)
    edge = np.zeros(occ.shape, bool)
    for axis in range(3):
        a = np.moveaxis(occ, axis, 0)
        e = np.moveaxis(edge, axis, 0)
        diff = a[1:] != a[:-1]
        e[1:] |= diff
        e[:-1] |= diff
    return edge


@dataclass
class Raster3D:
    """Occupancy of the true static obstacles (seabed, surface, prisms) on a 3D grid:
    `occ` True inside or on one; `sd` the exact signed distance (negative inside) at the
    nodes beside an occupancy edge, +-inf elsewhere (the 2D `Raster`'s meaning)."""

    grid: Grid3D
    occ: np.ndarray
    sd: np.ndarray


def seed_phi3d(occ: np.ndarray, sd: np.ndarray, grid: Grid3D) -> np.ndarray:
    """Level-set function for fast marching from the boundary of `occ` (grid.seed_phi in
    3D): the exact signed distance where it is known and agrees with `occ`, clipped to
    the larger spacing, +-that spacing elsewhere."""
    s = max(grid.res, grid.dz)
    phi = np.where(occ, -s, s)
    use = np.isfinite(sd) & ((sd <= 0) == occ)
    if use.any():
        tiny = 1e-6 * s
        val = np.clip(sd[use], -s, s)
        phi[use] = np.where(occ[use], np.minimum(val, -tiny), np.maximum(val, tiny))
    return phi


def horizontal_slice(values: np.ndarray, grid: Grid3D, z: float) -> np.ndarray:
    """A field (nz, ny, nx) at height z on every node of the plane (ny, nx): linear
    between the two layers around z (the trilinear look-up's), clamped at the border.
    The 3D view's slice at the vehicle's depth."""
    nz = values.shape[0]
    fz = min(max((z - grid.z0) / grid.dz, 0.0), nz - 1.0)
    iz = min(int(fz), nz - 2)
    wz = fz - iz
    return values[iz] * (1 - wz) + values[iz + 1] * wz


def vertical_section(values: np.ndarray, grid: Grid3D, xy: np.ndarray, step: float | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A field (nz, ny, nx) on the vertical surface over the polyline `xy` (m, 2),
    sampled every `step` m along it (default: the horizontal cell) at every layer:
    returns (s (k,) the distance along the polyline, the points' (x, y) (k, 2), the
    values (nz, k)). The 3D view's section along the route."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    step = grid.res if step is None else step
    seg = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, cum[-1] + 1e-9, step) if cum[-1] > 0 else np.zeros(1)
    pts = np.column_stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])
    nz = values.shape[0]
    X = np.broadcast_to(pts[:, 0], (nz, len(s)))
    Y = np.broadcast_to(pts[:, 1], (nz, len(s)))
    Z = np.broadcast_to(grid.zs[:, None], (nz, len(s)))
    return s, pts, trilinear(values, grid, X, Y, Z)
