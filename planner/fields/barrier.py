"""The fast-marching barrier field h (paper 4.2, Fig. 4) and its moving-obstacle terms.

Static part: the distance d from the boundary of the known obstacles by fast marching,
normalised, clipped at `alpha_clip` and normalised again, which is

    h = min(d / d_clip, 1),   d_clip = alpha_clip * max(d)   (or d_clip in metres)

kept signed (negative inside obstacles) so the zero level of the bilinear look-up lies
on the true boundary. The march stops at the band edge (scikit-fmm `narrow=`); for the
paper's relative d_clip, max(d) comes from an exact Euclidean distance transform.

Moving obstacles ("velocity-adjusted propagation"): each moving obstacle's own field is
marched once in its own frame with the speed raised ahead of it,

    F(p) = 1 + k_v |v| max(0, cos(angle(p - c, v))),

so arrival times are smaller ahead and the band reaches further ahead than behind. At
time t the field is that patch translated by v * t; h is the minimum of all terms. Which
t a predicted step uses is the MPC's `moving_prediction`: the step's own time
("translate") or the step's start for every step ("static", the paper's eq. 5).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import skfmm

from planner.world.geometry import MovingObstacle
from planner.world.grid import Grid, rasterise, seed_phi
from planner.world.interp import bilinear


@dataclass
class MovingTerm:
    """One moving obstacle's barrier: `h0` on `grid` in the obstacle's t = 0 frame."""

    index: int
    grid: Grid
    h0: np.ndarray
    velocity: tuple[float, float]

    def evaluate(self, x: np.ndarray, y: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, float)
        return bilinear(self.h0, self.grid, x - self.velocity[0] * t, y - self.velocity[1] * t)

    @functools.cached_property
    def reach(self) -> tuple[int, int, int, int] | None:
        """(iy0, iy1, ix0, ix1): the nodes of `h0` below 1, inclusive (None: none)."""
        below = self.h0 < 1.0
        rows, cols = np.flatnonzero(below.any(axis=1)), np.flatnonzero(below.any(axis=0))
        if rows.size == 0:
            return None
        return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])

    def window(self, t: float, grid: Grid) -> tuple[slice, slice] | None:
        """The nodes of `grid` (the map's) where this term is below 1 at time t: its
        reach moved by v t, a node wider each side for the interpolation, and out to the
        map's edge where the look-up clamps onto an edge of `h0` that it reaches (None:
        no node)."""
        if self.reach is None:
            return None
        iy0, iy1, ix0, ix1 = self.reach
        out = []
        for lo, hi, n, o, go, gn, v in (
                (iy0, iy1, self.h0.shape[0], self.grid.y0, grid.y0, grid.shape[0],
                 self.velocity[1]),
                (ix0, ix1, self.h0.shape[1], self.grid.x0, grid.x0, grid.shape[1],
                 self.velocity[0])):
            w_lo = o + (lo - 1) * self.grid.res + v * t  # world coordinates of the reach
            w_hi = o + (hi + 1) * self.grid.res + v * t
            a = 0 if lo <= 1 else max(0, int(np.floor((w_lo - go) / grid.res)) - 1)
            b = gn - 1 if hi >= n - 2 else min(gn - 1, int(np.ceil((w_hi - go) / grid.res)) + 1)
            if a > b:
                return None
            out.append(slice(a, b + 1))
        return out[0], out[1]


@dataclass
class BarrierField:
    """h over the map: a static grid field plus moving terms, h(x, y, t) = min of all."""

    grid: Grid
    h: np.ndarray
    d_clip: float
    movers: list[MovingTerm] = field(default_factory=list)

    def evaluate(self, x: np.ndarray, y: np.ndarray, t: np.ndarray | float = 0.0) -> np.ndarray:
        """h at points (x, y) and absolute times t (seconds), broadcast together."""
        out = bilinear(self.h, self.grid, x, y)
        for m in self.movers:
            out = np.minimum(out, m.evaluate(x, y, t))
        return out

    def on_grid(self, t: float = 0.0) -> np.ndarray:
        """h at every node of `grid` at time t (the live view's and REST's field): the
        static field as it is and each moving term interpolated only over the nodes it
        reaches then (`MovingTerm.window`; elsewhere it is 1, which the minimum of terms
        at most 1 leaves out), instead of `evaluate` on the whole mesh once per term:
        0.4 ms instead of 6 ms on moving-obstacles. Equal to `evaluate` on `grid.mesh()`
        to the last bits of rounding."""
        out = np.array(self.h, float)
        if out.max() > 1.0:  # a term's 1 would then change the minimum: the whole mesh
            return self.evaluate(*self.grid.mesh(), t)
        xs, ys = self.grid.xs, self.grid.ys
        for m in self.movers:
            w = m.window(t, self.grid)
            if w is not None:
                X, Y = np.meshgrid(xs[w[1]], ys[w[0]])
                out[w] = np.minimum(out[w], m.evaluate(X, Y, t))
        return out

    def static_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return bilinear(self.h, self.grid, x, y)


def distance_field(phi: np.ndarray, res: float, narrow: float | None = None) -> np.ndarray:
    """Signed distance (m) from the zero contour of phi; beyond `narrow`, +-narrow."""
    if narrow is None:
        return np.asarray(skfmm.distance(phi, dx=res), float)
    d = skfmm.distance(phi, dx=res, narrow=narrow)
    if np.ma.is_masked(d):
        return np.where(d.mask, np.where(phi < 0, -narrow, narrow), d.data)
    return np.asarray(d, float)


def max_distance(phi: np.ndarray, res: float) -> float:
    """The largest distance (m) from any node to the region phi < 0."""
    from scipy import ndimage  # imported on first use: startup time

    return float(ndimage.distance_transform_edt(phi >= 0, sampling=res).max())


def fmm_static_barrier(
    phi: np.ndarray,
    grid: Grid,
    alpha_clip: float = 0.2,
    d_clip: float | None = None,
) -> BarrierField:
    """The FMM barrier of the obstacles below the zero contour of `phi`.

    `d_clip` None follows the paper (alpha_clip * max(d)); a number in metres fixes the
    band. Either way the march stops at the band's edge.
    """
    if not (phi < 0).any():  # nothing known yet: the whole map is safe
        diag = float(np.hypot(*grid.shape) * grid.res)
        return BarrierField(grid, np.ones(grid.shape), d_clip or alpha_clip * diag)
    if d_clip is None:
        # max(d) from scipy's exact Euclidean distance transform (what the march
        # approximates, within 0.5 % of its maximum), so the march can stop at the band.
        d_clip_used = alpha_clip * max_distance(phi, grid.res)
    else:
        d_clip_used = d_clip
    d = distance_field(phi, grid.res, narrow=d_clip_used)
    h = np.clip(d / d_clip_used, -1.0, 1.0)
    return BarrierField(grid, h, d_clip_used)


def directional_speed(
    grid: Grid, centre: tuple[float, float], velocity: tuple[float, float], k_v: float
) -> np.ndarray:
    """F(p) = 1 + k_v |v| max(0, cos(angle(p - c, v))) on the grid nodes."""
    X, Y = grid.mesh()
    vx, vy = velocity
    speed = float(np.hypot(vx, vy))
    if speed == 0 or k_v == 0:
        return np.ones(grid.shape)
    px, py = X - centre[0], Y - centre[1]
    dist = np.hypot(px, py)
    dist[dist == 0] = 1.0
    cos = (px * vx + py * vy) / (dist * speed)
    return 1.0 + k_v * speed * np.maximum(0.0, cos)


def moving_arrival(
    obstacle: MovingObstacle, res: float, reach: float, k_v: float
) -> tuple[Grid, np.ndarray]:
    """Velocity-adjusted arrival time (m of clearance equivalent) around one obstacle.

    Marched on a patch in the obstacle's t = 0 frame that extends `reach` metres (the
    band the barrier needs) ahead of the obstacle; signed, negative inside.
    """
    from planner.world.geometry import StaticGeometry

    minx, miny, maxx, maxy = obstacle.shape0.bounds
    speed = float(np.hypot(*obstacle.velocity))
    pad = reach * (1.0 + k_v * speed) + 3 * res
    x0 = np.floor((minx - pad) / res) * res
    y0 = np.floor((miny - pad) / res) * res
    nx = int(np.ceil((maxx + pad - x0) / res)) + 1
    ny = int(np.ceil((maxy + pad - y0) / res)) + 1
    grid = Grid((ny, nx), res, x0, y0)
    raster = rasterise(StaticGeometry.build([obstacle.shape0], [obstacle.index]), grid)
    phi = seed_phi(raster.occ, raster.sd, res)
    centre = ((minx + maxx) / 2, (miny + maxy) / 2)
    if obstacle.circle is not None:
        centre = obstacle.circle[:2]
    speedf = directional_speed(grid, centre, obstacle.velocity, k_v)
    T = np.asarray(skfmm.travel_time(phi, speedf, dx=res), float)
    return grid, np.where(phi < 0, -T, T)


def moving_term(
    obstacle: MovingObstacle, res: float, d_clip: float, k_v: float,
    cache: dict | None = None,
) -> MovingTerm:
    """The moving obstacle's barrier for band `d_clip`; the march is cached per obstacle
    and only redone when the band grows beyond what the cached patch covers."""
    key = obstacle.index
    hit = cache.get(key) if cache is not None else None
    if hit is None or hit[0] < d_clip:
        reach = max(d_clip, 1.0) * 1.25
        g, T = moving_arrival(obstacle, res, reach, k_v)
        hit = (reach, g, T)
        if cache is not None:
            cache[key] = hit
    _, g, T = hit
    return MovingTerm(obstacle.index, g, np.clip(T / d_clip, -1.0, 1.0), obstacle.velocity)
