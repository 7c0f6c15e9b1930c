"""The FMM barrier field h of a 3D world and its moving-obstacle terms (barrier.py's
method on the 3D grid, issue 22).

Static part: h = min(d / d_clip, 1), d the signed distance (m) from the known
obstacles' boundary (the seabed, the surface and the prisms seen) by scikit-fmm's N-D
narrow-band march with a spacing per axis, d_clip = alpha_clip max(d) (the paper) or a
fixed band in metres. Moving obstacles: each mover's own field marched once in its
t = 0 frame with the speed raised ahead of it, F = 1 + k_v |v| max(0, cos(angle(p - c,
v))), in 3D (v with its vertical part), looked up translated by v t; a full-height mover
(no z extent) has the 2D term (barrier.moving_arrival), the same at every height.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import skfmm

from planner.fields.barrier import moving_arrival
from planner.world.geometry3d import MovingPrism, prism_distance
from planner.world.grid3d import Grid3D, near_boundary3d, seed_phi3d, trilinear


@dataclass
class MovingTerm3D:
    """One moving obstacle's barrier: `h0` on the patch `grid` in its t = 0 frame."""

    index: int
    grid: Grid3D
    h0: np.ndarray
    velocity: tuple[float, float, float]

    def evaluate(self, x, y, z, t) -> np.ndarray:
        t = np.asarray(t, float)
        vx, vy, vz = self.velocity
        return trilinear(self.h0, self.grid, x - vx * t, y - vy * t, z - vz * t)


@dataclass
class Barrier3D:
    """h over the 3D grid: the static field plus moving terms, h(x, y, z, t) = min."""

    grid: Grid3D
    h: np.ndarray
    d_clip: float
    movers: list = field(default_factory=list)

    def evaluate(self, x, y, z, t=0.0) -> np.ndarray:
        out = trilinear(self.h, self.grid, x, y, z)
        for m in self.movers:
            out = np.minimum(out, m.evaluate(x, y, z, t))
        return out

    def static_at(self, x, y, z) -> np.ndarray:
        return trilinear(self.h, self.grid, x, y, z)


def distance_field3d(phi: np.ndarray, grid: Grid3D, narrow: float | None = None
                     ) -> np.ndarray:
    """Signed distance (m) from the zero level of phi; beyond `narrow`, +-narrow."""
    if narrow is None:
        return np.asarray(skfmm.distance(phi, dx=grid.spacing), float)
    d = skfmm.distance(phi, dx=grid.spacing, narrow=narrow)
    if np.ma.is_masked(d):
        return np.where(d.mask, np.where(phi < 0, -narrow, narrow), d.data)
    return np.asarray(d, float)


def distance_transform3d(occ: np.ndarray, grid: Grid3D) -> np.ndarray:
    """The exact Euclidean distance (m) from every node to the nearest blocked node."""
    from scipy import ndimage  # imported on first use: startup time

    return ndimage.distance_transform_edt(~occ, sampling=grid.spacing)


def fmm_static_barrier3d(phi: np.ndarray, grid: Grid3D, alpha_clip: float = 0.2,
                         d_clip: float | None = None) -> Barrier3D:
    """The FMM barrier of the obstacles below the zero level of `phi` (nz, ny, nx)."""
    if not (phi < 0).any():
        nz, ny, nx = grid.shape
        diag = float(np.sqrt((ny * grid.res) ** 2 + (nx * grid.res) ** 2
                              + (nz * grid.dz) ** 2))
        return Barrier3D(grid, np.ones(grid.shape), d_clip or alpha_clip * diag)
    band = d_clip
    if band is None:
        band = alpha_clip * float(distance_transform3d(phi < 0, grid).max())
    d = distance_field3d(phi, grid, narrow=band)
    return Barrier3D(grid, np.clip(d / band, -1.0, 1.0), band)


def _directional_speed3d(X, Y, Z, centre, velocity, k_v) -> np.ndarray:
    v = np.asarray(velocity, float)
    speed = float(np.linalg.norm(v))
    if speed == 0 or k_v == 0:
        return np.ones(X.shape)
    px, py, pz = X - centre[0], Y - centre[1], Z - centre[2]
    dist = np.sqrt(px * px + py * py + pz * pz)
    dist[dist == 0] = 1.0
    cos = (px * v[0] + py * v[1] + pz * v[2]) / (dist * speed)
    return 1.0 + k_v * speed * np.maximum(0.0, cos)


def moving_arrival3d(mover: MovingPrism, world: Grid3D, reach: float, k_v: float
                     ) -> tuple[Grid3D, np.ndarray]:
    """Velocity-adjusted arrival time (m, signed: negative inside) around one moving
    prism, on a patch of the world's spacing in its t = 0 frame reaching `reach` metres
    (stretched ahead) beyond it. A full-height mover: the 2D patch as two layers over
    the world's depth."""
    res, dz = world.res, world.dz
    if not (np.isfinite(mover.z_min) and np.isfinite(mover.z_max)):
        g2, T2 = moving_arrival(mover.plane, res, reach, k_v)
        ny, nx = T2.shape
        patch = Grid3D((2, ny, nx), g2.res, world.top - world.z0, g2.x0, g2.y0, world.z0)
        return patch, np.stack([T2, T2])
    minx, miny, maxx, maxy = mover.plane.shape0.bounds
    speed = float(np.linalg.norm(mover.velocity3))
    pad = reach * (1.0 + k_v * speed) + 3 * max(res, dz)
    x0 = np.floor((minx - pad) / res) * res
    y0 = np.floor((miny - pad) / res) * res
    z0 = np.floor((mover.z_min - pad) / dz) * dz
    nx = int(np.ceil((maxx + pad - x0) / res)) + 1
    ny = int(np.ceil((maxy + pad - y0) / res)) + 1
    nz = int(np.ceil((mover.z_max + pad - z0) / dz)) + 1
    patch = Grid3D((nz, ny, nx), res, dz, x0, y0, z0)
    X, Y, Z = patch.mesh()
    d = prism_distance(_footprint(mover, X[0], Y[0])[None], Z, mover.z_min, mover.z_max)
    occ = d <= 0
    sd = np.where(occ, -np.inf, np.inf)
    band = near_boundary3d(occ)
    sd[band] = d[band]
    phi = seed_phi3d(occ, sd, patch)
    if mover.plane.circle is not None:
        cx, cy = mover.plane.circle[:2]
    else:
        cx, cy = (minx + maxx) / 2, (miny + maxy) / 2
    centre = (cx, cy, (mover.z_min + mover.z_max) / 2)
    speedf = _directional_speed3d(X, Y, Z, centre, mover.velocity3, k_v)
    T = np.asarray(skfmm.travel_time(phi, speedf, dx=patch.spacing), float)
    return patch, np.where(phi < 0, -T, T)


def _footprint(mover: MovingPrism, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The mover's 2D signed distance at t = 0 on a layer's nodes."""
    return mover.plane.signed_distance(X, Y, np.zeros(X.shape))


def moving_term3d(mover: MovingPrism, world: Grid3D, d_clip: float, k_v: float,
                  cache: dict | None = None) -> MovingTerm3D:
    """The moving prism's barrier for band `d_clip` (barrier.moving_term's caching)."""
    key = mover.index
    hit = cache.get(key) if cache is not None else None
    if hit is None or hit[0] < d_clip:
        reach = max(d_clip, 1.0) * 1.25
        g, T = moving_arrival3d(mover, world, reach, k_v)
        hit = (reach, g, T)
        if cache is not None:
            cache[key] = hit
    _, g, T = hit
    return MovingTerm3D(mover.index, g, np.clip(T / d_clip, -1.0, 1.0), mover.velocity3)
