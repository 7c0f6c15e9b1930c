"""True obstacle geometry of a 3D world: exact distances, collisions and the raster.

The obstacles of a world with depth are
- the seabed (planner/world/seabed.py, a triangulated height lattice) and the surface,
  the plane z = top: both obstacles (the water lies between them);
- prisms: a scenario obstacle's 2D shape (polygon, circle, raster) between `z_min` and
  `z_max`; without them it spans seabed to surface, as in 2D (those "full" prisms are
  one 2D union, `full`, with the 2D exact clearance);
- moving prisms: a circle or polygon of given z extent moving rigidly at a constant 3D
  velocity (`MovingPrism`; a full-height mover moves horizontally only).

Signed distances (m, negative inside) are exact: a prism is a product of its footprint
and its height interval, so outside it the distance is hypot(max(d2, 0), max(dz, 0))
(d2 the footprint's signed distance, dz the vertical one) and inside max(d2, dz). Of a
union, the least distance outside; inside, the least deep part's (exact where parts do
not overlap; it only seeds the fields' zero level between a node and its neighbour).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from planner.world.geometry import (
    MovingObstacle,
    StaticGeometry,
    moving_obstacles,
    obstacle_geometry,
)
from planner.world.grid import rasterise
from planner.world.grid3d import Grid3D, Raster3D, near_boundary3d
from planner.world.seabed import Seabed


def z_extent(obs: Any) -> tuple[float, float]:
    """(z_min, z_max) of a scenario obstacle; -inf / +inf where absent (seabed, surface)."""
    lo, hi = getattr(obs, "z_min", None), getattr(obs, "z_max", None)
    return (-math.inf if lo is None else float(lo)), (math.inf if hi is None else float(hi))


def _vertical(z: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Signed vertical distance to the interval [lo, hi] (negative inside)."""
    return np.maximum(lo - z, z - hi)


def prism_distance(d2: np.ndarray, z: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """A prism's exact signed distance from its footprint's signed distance d2 and the
    points' heights z."""
    dz = _vertical(z, lo, hi)
    inside = (d2 < 0) & (dz < 0)
    return np.where(inside, np.maximum(d2, dz),
                    np.hypot(np.maximum(d2, 0.0), np.maximum(dz, 0.0)))


def union_distance(parts: Sequence[np.ndarray]) -> np.ndarray:
    """Signed distance of a union from its parts' (the least outside, the least deep
    inside one)."""
    stack = np.stack(parts)
    neg = np.where(stack < 0, stack, -np.inf).max(axis=0)
    return np.where(np.isfinite(neg), neg, stack.min(axis=0))


@dataclass
class Prism:
    """A static obstacle between z_min and z_max (finite: a full-height one is in the
    2D union)."""

    index: int
    shape: Any  # shapely geometry
    z_min: float
    z_max: float

    def signed_distance(self, x, y, z) -> np.ndarray:
        x, y, z = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, z)))
        return prism_distance(footprint_distance(self.shape, x, y), z, self.z_min, self.z_max)


def footprint_distance(shape, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Exact 2D signed distance to a shapely (multi)polygon."""
    pts = shapely.points(np.ravel(x), np.ravel(y))
    d = shapely.distance(pts, shape.boundary).reshape(np.shape(x))
    return np.where(shapely.intersects_xy(shape, x, y), -d, d)


@dataclass(frozen=True)
class MovingPrism:
    """A moving obstacle of a 3D world: the 2D mover (footprint, horizontal velocity)
    between z_min and z_max at t = 0, moving up at `vz` m/s."""

    plane: MovingObstacle
    z_min: float
    z_max: float
    vz: float = 0.0

    @property
    def index(self) -> int:
        return self.plane.index

    @property
    def velocity3(self) -> tuple[float, float, float]:
        return (*self.plane.velocity, self.vz)

    def z_range(self, t) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, float)
        return self.z_min + self.vz * t, self.z_max + self.vz * t

    def signed_distance(self, x, y, z, t) -> np.ndarray:
        x, y, z, t = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, z, t)))
        d2 = self.plane.signed_distance(x, y, t)
        lo, hi = self.z_range(t)
        dz = np.maximum(lo - z, z - hi)
        inside = (d2 < 0) & (dz < 0)
        return np.where(inside, np.maximum(d2, dz),
                        np.hypot(np.maximum(d2, 0.0), np.maximum(dz, 0.0)))


@dataclass
class Geometry3D:
    """The static obstacles of a 3D world: the seabed, the surface at `top`, the
    full-height prisms' 2D union `full` and the other prisms `partial`."""

    seabed: Seabed
    top: float
    full: StaticGeometry
    partial: list[Prism] = field(default_factory=list)

    def parts_distance(self, x, y, z) -> dict[str, np.ndarray]:
        """Each part's signed distance at the points: 'seabed', 'surface', 'full' (the
        2D union, absent when empty) and one per partial prism ('prism<i>')."""
        x, y, z = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, z)))
        out = {"seabed": self.seabed.signed_distance(x, y, z), "surface": self.top - z}
        if not self.full.empty:
            out["full"] = self.full.signed_distance(x, y)
        for p in self.partial:
            out[f"prism{p.index}"] = p.signed_distance(x, y, z)
        return out

    def signed_distance(self, x, y, z) -> np.ndarray:
        """Exact signed distance (m) to the nearest static obstacle."""
        return union_distance(list(self.parts_distance(x, y, z).values()))

    def depth_distance(self, x, y, z) -> np.ndarray:
        """Signed distance to the seabed or the surface alone."""
        x, y, z = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, z)))
        return np.minimum(self.seabed.signed_distance(x, y, z), self.top - z)

    def hit_index(self, x: float, y: float, z: float) -> int | str | None:
        """What holds (x, y, z) strictly inside: "seabed", "surface", an obstacle's
        scenario index, or None (in the water)."""
        if z >= self.top:
            return "surface"
        if float(self.seabed.signed_distance(x, y, z)) < 0:
            return "seabed"
        hit = self.full.hit_index(x, y)
        if hit is not None:
            return hit
        for p in self.partial:
            if float(p.signed_distance(x, y, z)) < 0:
                return p.index
        return None


def build_geometry3d(obstacles: Sequence[Any], seabed: Seabed, top: float) -> Geometry3D:
    """The static obstacles of a scenario's `obstacles` in a 3D world."""
    full, idx, partial = [], [], []
    for i, obs in enumerate(obstacles):
        if obs.kind != "raster" and obs.moving:
            continue
        g = obstacle_geometry(obs)
        if g.is_empty:
            continue
        lo, hi = z_extent(obs)
        if lo == -math.inf and hi == math.inf:
            full.append(g)
            idx.append(i)
        else:
            shapely.prepare(g)
            partial.append(Prism(i, g, lo, hi))
    return Geometry3D(seabed, top, StaticGeometry.build(full, idx), partial)


def moving_prisms(scenario: Any) -> list[MovingPrism]:
    """The moving obstacles of a 3D world (a scenario with `obstacles`)."""
    out = []
    for m in moving_obstacles(scenario):
        obs = scenario.obstacles[m.index]
        lo, hi = z_extent(obs)
        v = obs.velocity
        out.append(MovingPrism(m, lo, hi, float(v[2]) if len(v) > 2 else 0.0))
    return out


def rasterise3d(geometry: Geometry3D, grid: Grid3D) -> Raster3D:
    """The static obstacles on the 3D grid: occupancy (inside or on) and the exact signed
    distance at the nodes beside an occupancy edge."""
    nz, ny, nx = grid.shape
    plane = grid.plane
    X, Y = plane.mesh()
    zs = grid.zs[:, None, None]
    occ = zs <= geometry.seabed.height(X, Y)[None]
    occ = occ | (zs >= geometry.top)
    if not geometry.full.empty:
        occ = occ | rasterise(geometry.full, plane).occ[None]
    for p in geometry.partial:
        layers = (zs[:, 0, 0] >= p.z_min) & (zs[:, 0, 0] <= p.z_max)
        if layers.any():
            foot = shapely.intersects_xy(p.shape, X, Y)
            occ[layers] |= foot[None]
    occ = np.broadcast_to(occ, grid.shape).copy()
    sd = np.where(occ, -np.inf, np.inf)
    band = near_boundary3d(occ)
    if band.any():
        iz, iy, ix = np.nonzero(band)
        sd[band] = geometry.signed_distance(grid.x0 + grid.res * ix, grid.y0 + grid.res * iy,
                                            grid.z0 + grid.dz * iz)
    return Raster3D(grid, occ, sd)


def grow_raster3d(geometry: Geometry3D, raster: Raster3D, radius: float) -> Raster3D:
    """The raster of the obstacles grown by `radius` m (the configuration space of a ball
    hull): the nodes no farther than `radius` from an obstacle, the exact signed distance
    minus `radius` beside the new edges; the same raster when radius is 0."""
    if radius <= 0:
        return raster
    from scipy import ndimage  # imported on first use: startup time

    g = raster.grid
    far = ndimage.distance_transform_edt(~raster.occ, sampling=g.spacing)
    near = ~raster.occ & (far <= radius + 2 * max(g.res, g.dz))
    iz, iy, ix = np.nonzero(near)
    occ = raster.occ.copy()
    d = geometry.signed_distance(g.x0 + g.res * ix, g.y0 + g.res * iy, g.z0 + g.dz * iz)
    occ[iz[d <= radius], iy[d <= radius], ix[d <= radius]] = True
    sd = np.where(occ, -np.inf, np.inf)
    band = near_boundary3d(occ)
    bz, by, bx = np.nonzero(band)
    sd[band] = geometry.signed_distance(g.x0 + g.res * bx, g.y0 + g.res * by,
                                        g.z0 + g.dz * bz) - radius
    return Raster3D(g, occ, sd)
