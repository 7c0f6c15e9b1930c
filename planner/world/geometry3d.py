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

    def contains(self, x, y, z) -> np.ndarray:
        """Whether points lie inside or on an obstacle (the raster's rule), without a
        distance."""
        x, y, z = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, z)))
        out = (z >= self.top) | (z <= self.seabed.height(x, y))
        if not self.full.empty:
            out |= self.full.contains(x, y)
        for p in self.partial:
            out |= (z >= p.z_min) & (z <= p.z_max) & shapely.intersects_xy(p.shape, x, y)
        return out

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
        edge_safe(geometry, grid, occ, sd)
    return Raster3D(grid, occ, sd)


def _node_xyz(grid: Grid3D, flat: np.ndarray) -> np.ndarray:
    iz, rem = np.divmod(flat, grid.shape[1] * grid.shape[2])
    iy, ix = np.divmod(rem, grid.shape[2])
    return np.column_stack([grid.x0 + grid.res * ix, grid.y0 + grid.res * iy,
                            grid.z0 + grid.dz * iz])


def edge_safe(geometry: Geometry3D, grid: Grid3D, occ: np.ndarray, sd: np.ndarray,
              iterations: int = 14) -> None:
    """Make the fast march's seed safe at edges and corners (in place on `sd` at the
    blocked nodes beside the water). The march places the boundary between a blocked
    node O and a free neighbour F by the linear crossing of their values, F's distance
    dx phi_F / (phi_F - phi_O): exact for a plane, too far from F where O lies on one
    face and the crossing toward F on another (a node on a wall's side face under its
    top: phi_O = 0, the top 0.8 m above O, so the node above read 1 m where it is 0.2 m
    from the top). Per axis pair the true crossing is found (the linear one where the
    exact signed distance is linear along the segment, its midpoint says; else by
    bisection to 2^-14 of the cell), and phi_O lowered until no pair's crossing lies
    farther from F than the true one: the seed can only come out nearer the obstacle
    there, never farther."""
    nz, ny, nx = grid.shape
    flat_occ = occ.ravel()
    flat_sd = sd.ravel()
    strides = (ny * nx, nx, 1)
    spacing = grid.spacing
    need = np.zeros(occ.size)  # the least -phi_O each blocked node's pairs ask for
    for axis in range(3):
        for step in (-1, 1):
            src = np.flatnonzero(np.isfinite(flat_sd) & ~flat_occ)  # free band nodes F
            coord = np.unravel_index(src, grid.shape)[axis]
            ok = (coord + step >= 0) & (coord + step < grid.shape[axis])
            src = src[ok]
            dst = src + step * strides[axis]
            blocked = flat_occ[dst]
            src, dst = src[blocked], dst[blocked]
            if not src.size:
                continue
            f, o = flat_sd[src], flat_sd[dst]
            o = np.where(np.isfinite(o), o, -spacing[axis])
            pf, po = _node_xyz(grid, src), _node_xyz(grid, dst)
            mid = geometry.signed_distance(*((pf + po) / 2).T)
            linear = np.abs(mid - (f + o) / 2) <= 1e-9 * spacing[axis] + 1e-12
            a = spacing[axis] * f / (f - o)  # F's distance to the crossing, when linear
            bend = np.flatnonzero(~linear)
            if bend.size:
                lo, hi = np.zeros(bend.size), np.ones(bend.size)  # F at 0, O at 1
                p0, p1 = pf[bend], po[bend]
                for _ in range(iterations):
                    t = (lo + hi) / 2
                    inside = geometry.contains(*(p0 + t[:, None] * (p1 - p0)).T)
                    hi = np.where(inside, t, hi)
                    lo = np.where(inside, lo, t)
                a[bend] = spacing[axis] * lo
            a = np.maximum(a, 1e-9 * spacing[axis])
            np.maximum.at(need, dst, f * (spacing[axis] / a - 1.0))
    rows = np.flatnonzero(need > 0)
    flat_sd[rows] = np.minimum(flat_sd[rows], -need[rows])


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
