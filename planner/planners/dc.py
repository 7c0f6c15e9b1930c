"""MPC-DC: the same MPC as MPC-FMCBF with `h` from obstacles abstracted as circles
(paper section 6, ref. [24]; method page section 5).

The known obstacle nodes are grouped into clusters (8-connected components,
`scipy.ndimage.label`); a cluster larger than `tile` metres is split along a square
tile grid, so a coastline becomes a chain of circles instead of one circle swallowing
the map (`tile = 0` keeps whole clusters: the literal abstraction). Each piece becomes
the circle about its centroid that encloses all its nodes plus one cell (the true
boundary lies within a cell of the last blocked node). Then

    h = min over circles of (|p - c| - radius) / d_clip, clipped to [-1, 1],

with the same band `d_clip` as the FMM barrier (the paper's alpha_clip * max(d) of the
known map, or `d_clip` in metres), so the two differ only in the obstacle geometry.
Moving obstacles keep their exact shape as a circle of their own (`circle` obstacles
are circles already; polygons get their enclosing circle), h = (distance - radius) /
d_clip, translated with them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.fields.barrier import BarrierField, MovingTerm, max_distance
from planner.grid import Grid, seed_phi
from planner.planners.base import check_range, register
from planner.planners.mpc import MPCParams, MPCPlanner
from planner.sonar import KnownMap


@dataclass(frozen=True)
class DCParams(MPCParams):
    """MPC parameters plus the circle abstraction's tile size."""

    tile: float = 4.0
    """Largest piece of a cluster that one circle covers, metres (0: whole clusters)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("tile", self.tile, 0.0, 1e4)


def obstacle_circles(occ: np.ndarray, grid: Grid, tile: float = 0.0) -> np.ndarray:
    """Circles (n, 3) [cx, cy, radius] enclosing the clusters of blocked nodes."""
    from scipy import ndimage  # imported on first use: startup time

    labels, n = ndimage.label(occ, structure=np.ones((3, 3), bool))
    if n == 0:
        return np.zeros((0, 3))
    iy, ix = np.nonzero(labels)
    lab = labels[iy, ix].astype(np.int64) - 1  # clusters 0..n-1
    if tile > 0:
        k = max(1, int(round(tile / grid.res)))
        tiles_x = (occ.shape[1] + k - 1) // k
        key = (lab * ((occ.shape[0] + k - 1) // k) + iy // k) * tiles_x + ix // k
        _, lab = np.unique(key, return_inverse=True)
    x, y = grid.x0 + ix * grid.res, grid.y0 + iy * grid.res
    m = int(lab.max()) + 1
    cnt = np.bincount(lab, minlength=m)
    cx = np.bincount(lab, x, m) / cnt
    cy = np.bincount(lab, y, m) / cnt
    r = np.zeros(m)
    np.maximum.at(r, lab, np.hypot(x - cx[lab], y - cy[lab]))
    return np.column_stack([cx, cy, r + grid.res])


def circle_distance(circles: np.ndarray, grid: Grid, chunk: int = 64) -> np.ndarray:
    """min over circles of (distance to centre - radius) at every node (m)."""
    X, Y = grid.mesh()
    out = np.full(grid.shape, np.inf)
    for k in range(0, len(circles), chunk):
        c = circles[k:k + chunk]
        d = np.hypot(X[..., None] - c[:, 0], Y[..., None] - c[:, 1]) - c[:, 2]
        out = np.minimum(out, d.min(axis=-1))
    return out


@register
class DCPlanner(MPCPlanner):
    """MPC with circle-distance constraints as its barrier; the rest is MPC-FMCBF's."""

    name = "mpc-dc"
    Params = DCParams

    def build_barrier(self, known: KnownMap) -> BarrierField:
        g, p = self.grid, self.params
        self.circles = obstacle_circles(known.occ, g, p.tile)
        if not len(self.circles):
            diag = float(np.hypot(*g.shape) * g.res)
            return BarrierField(g, np.ones(g.shape), p.d_clip or p.alpha_clip * diag)
        if p.d_clip is not None:
            d_clip = p.d_clip
        else:  # the FMM barrier's band, from the same known map
            d_clip = p.alpha_clip * max_distance(seed_phi(known.occ, known.raster.sd, g.res),
                                                 g.res)
        d = circle_distance(self.circles, g)
        return BarrierField(g, np.clip(d / d_clip, -1.0, 1.0), d_clip)

    def build_moving_terms(self, tracks: list, d_clip: float) -> list:
        terms = []
        for m in tracks:
            if m.circle is not None:
                cx, cy, rad = m.circle
            else:
                minx, miny, maxx, maxy = m.shape0.bounds
                cx, cy = (minx + maxx) / 2, (miny + maxy) / 2
                rad = float(np.max(np.hypot(*(np.asarray(m.shape0.exterior.coords)
                                               - (cx, cy)).T)))

            terms.append(_circle_term(m, cx, cy, rad, self.grid.res, d_clip, self._mover_cache))
        return terms


def _circle_term(m, cx: float, cy: float, rad: float, res: float, d_clip: float, cache):
    """The moving circle's h on a patch in its t = 0 frame."""
    key = ("circle", m.index, d_clip)
    if cache is not None and key in cache:
        return cache[key]
    pad = d_clip + 3 * res
    x0 = np.floor((cx - rad - pad) / res) * res
    y0 = np.floor((cy - rad - pad) / res) * res
    n = int(np.ceil((2 * (rad + pad)) / res)) + 2
    grid = Grid((n, n), res, x0, y0)
    X, Y = grid.mesh()
    h0 = np.clip((np.hypot(X - cx, Y - cy) - rad) / d_clip, -1.0, 1.0)
    term = MovingTerm(m.index, grid, h0, m.velocity)
    if cache is not None:
        cache[key] = term
    return term

