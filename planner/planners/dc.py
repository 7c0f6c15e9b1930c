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
`dc_shape=ellipse` abstracts each piece as an ellipse instead (ref. [24] writes its
obstacles as ellipse equations): along the piece's principal axes, enclosing every
node's cell, with the exact point-to-ellipse distance outside. `self.circles` then holds
[cx, cy, a, b, theta] rows.
Moving obstacles keep their exact shape as a circle of their own (`circle` obstacles
are circles already; polygons get their enclosing circle), h = (distance - radius) /
d_clip, translated with them.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from planner.fields.barrier import BarrierField, MovingTerm, max_distance
from planner.planners.base import param, register, typed_params
from planner.planners.mpc import MPCParams, MPCPlanner
from planner.sensing.sonar import KnownMap
from planner.world.grid import Grid, seed_phi


@typed_params
class DCParams(MPCParams):
    """MPC parameters plus the abstraction's tile size and shape."""

    tile: Annotated[float, param(
        "Largest piece of a cluster that one shape covers (0: whole clusters). The paper's "
        "MPC-DC passes the narrow waterway's 3 m gaps; 2 m is the coarsest tile of {1 cell, 2 m, "
        "4 m} with which ours does (4 m circles overhang the gaps and stall).",
        "m", ge=0.0, le=1e4)] = 2.0
    dc_shape: Annotated[Literal["circle", "ellipse"], param(
        "Each piece abstracted as its enclosing circle, or as an enclosing ellipse along its "
        "principal axes (ref. [24]'s elliptical obstacle equation).")] = "circle"


def obstacle_pieces(occ: np.ndarray, grid: Grid, tile: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Blocked nodes' coordinates (x, y) and the piece each belongs to (8-connected
    clusters, split along a square `tile`-metre grid when tile > 0), and the count."""
    from scipy import ndimage  # imported on first use: startup time

    labels, n = ndimage.label(occ, structure=np.ones((3, 3), bool))
    if n == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, np.int64), 0
    iy, ix = np.nonzero(labels)
    lab = labels[iy, ix].astype(np.int64) - 1  # clusters 0..n-1
    if tile > 0:
        k = max(1, int(round(tile / grid.res)))
        tiles_x = (occ.shape[1] + k - 1) // k
        key = (lab * ((occ.shape[0] + k - 1) // k) + iy // k) * tiles_x + ix // k
        _, lab = np.unique(key, return_inverse=True)
    x, y = grid.x0 + ix * grid.res, grid.y0 + iy * grid.res
    return x, y, lab, int(lab.max()) + 1


def obstacle_circles(occ: np.ndarray, grid: Grid, tile: float = 0.0) -> np.ndarray:
    """Circles (n, 3) [cx, cy, radius] enclosing the pieces of blocked nodes."""
    x, y, lab, m = obstacle_pieces(occ, grid, tile)
    if m == 0:
        return np.zeros((0, 3))
    cnt = np.bincount(lab, minlength=m)
    cx = np.bincount(lab, x, m) / cnt
    cy = np.bincount(lab, y, m) / cnt
    r = np.zeros(m)
    np.maximum.at(r, lab, np.hypot(x - cx[lab], y - cy[lab]))
    return np.column_stack([cx, cy, r + grid.res])


def obstacle_ellipses(occ: np.ndarray, grid: Grid, tile: float = 0.0) -> np.ndarray:
    """Ellipses (n, 5) [cx, cy, a, b, theta] enclosing the pieces of blocked nodes.

    Axes along the piece's principal axes, aspect sqrt of the covariance's eigenvalues
    (each plus res^2 / 12, a cell's own spread), scaled so the ellipse encloses the
    square of half-side one cell around every node (the true boundary lies within a
    cell of the last blocked node, as for the circles)."""
    x, y, lab, m = obstacle_pieces(occ, grid, tile)
    if m == 0:
        return np.zeros((0, 5))
    cnt = np.bincount(lab, minlength=m)
    cx = np.bincount(lab, x, m) / cnt
    cy = np.bincount(lab, y, m) / cnt
    dx, dy = x - cx[lab], y - cy[lab]
    reg = grid.res**2 / 12
    sxx = np.bincount(lab, dx * dx, m) / cnt + reg
    syy = np.bincount(lab, dy * dy, m) / cnt + reg
    sxy = np.bincount(lab, dx * dy, m) / cnt
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # major axis direction
    tr, det = sxx + syy, sxx * syy - sxy**2
    disc = np.sqrt(np.maximum(tr**2 / 4 - det, 0.0))
    ratio = np.sqrt((tr / 2 + disc) / np.maximum(tr / 2 - disc, 1e-12))  # a / b >= 1
    c, s = np.cos(theta)[lab], np.sin(theta)[lab]
    beta = np.zeros(m)
    e = grid.res
    for ox, oy in ((e, e), (e, -e), (-e, e), (-e, -e)):
        px, py = dx + ox, dy + oy
        along, across = c * px + s * py, -s * px + c * py
        np.maximum.at(beta, lab, np.hypot(along / ratio[lab], across))
    return np.column_stack([cx, cy, ratio * beta, beta, theta])


def circle_distance(circles: np.ndarray, grid: Grid, band: float | None = None,
                    compiled: bool = False, chunk: int = 64) -> np.ndarray:
    """min over circles of (distance to centre - radius) at every node (m); with `band`,
    exact where it is below `band` and at least `band` elsewhere (each circle touches only
    the nodes within radius + band of its centre: what h = clip(d / d_clip) needs).
    `compiled`: the same band field from the numba loop (_dc_kernel.py), bit for bit."""
    if band is not None and compiled and len(circles):
        from planner.planners._dc_kernel import circle_min

        return circle_min(np.ascontiguousarray(circles, float), grid.shape[0], grid.shape[1],
                          float(grid.x0), float(grid.y0), float(grid.res), float(band))
    X, Y = grid.mesh()
    out = np.full(grid.shape, np.inf)
    if band is None:
        for k in range(0, len(circles), chunk):
            c = circles[k:k + chunk]
            d = np.hypot(X[..., None] - c[:, 0], Y[..., None] - c[:, 1]) - c[:, 2]
            out = np.minimum(out, d.min(axis=-1))
        return out
    for cx, cy, r in circles:
        i0, i1, j0, j1 = _window(grid, cx, cy, r + band + grid.res)
        if i0 < i1 and j0 < j1:
            d = np.hypot(X[i0:i1, j0:j1] - cx, Y[i0:i1, j0:j1] - cy) - r
            np.minimum(out[i0:i1, j0:j1], d, out=out[i0:i1, j0:j1])
    return out


def _window(grid: Grid, cx: float, cy: float, reach: float) -> tuple[int, int, int, int]:
    """Row and column ranges of the nodes within `reach` of (cx, cy) along each axis."""
    i0 = max(0, int(np.floor((cy - reach - grid.y0) / grid.res)))
    i1 = min(grid.shape[0], int(np.ceil((cy + reach - grid.y0) / grid.res)) + 1)
    j0 = max(0, int(np.floor((cx - reach - grid.x0) / grid.res)))
    j1 = min(grid.shape[1], int(np.ceil((cx + reach - grid.x0) / grid.res)) + 1)
    return i0, i1, j0, j1


def ellipse_distance(px: np.ndarray, py: np.ndarray, a: float, b: float) -> np.ndarray:
    """Signed distance (m) from points in the ellipse's own frame (axes a >= b along x
    and y) to the ellipse: exact outside (bisection on Eberly's parameter t), and
    b (q - 1) inside (q = the ellipse equation's root, a lower bound of the depth)."""
    x, y = np.abs(px), np.abs(py)
    q = np.hypot(x / a, y / b)
    out = q > 1
    d = b * (q - 1.0)
    if out.any():
        xo, yo = x[out], y[out]
        lo = np.zeros_like(xo)
        hi = np.hypot(a * xo, b * yo)
        for _ in range(48):  # F(t) = (a x/(t+a^2))^2 + (b y/(t+b^2))^2 - 1, decreasing
            t = 0.5 * (lo + hi)
            f = (a * xo / (t + a * a)) ** 2 + (b * yo / (t + b * b)) ** 2 - 1.0
            lo, hi = np.where(f > 0, t, lo), np.where(f > 0, hi, t)
        t = 0.5 * (lo + hi)
        d[out] = np.hypot(xo - a * a * xo / (t + a * a), yo - b * b * yo / (t + b * b))
    return d


def ellipses_distance(ellipses: np.ndarray, grid: Grid, band: float) -> np.ndarray:
    """min over ellipses of the signed distance at every node (m), exact up to `band`
    outside each ellipse (beyond it at least `band`)."""
    X, Y = grid.mesh()
    out = np.full(grid.shape, np.inf)
    for cx, cy, a, b, th in ellipses:
        i0, i1, j0, j1 = _window(grid, cx, cy, a + band + grid.res)
        if i0 >= i1 or j0 >= j1:
            continue
        ox, oy = X[i0:i1, j0:j1] - cx, Y[i0:i1, j0:j1] - cy
        c, s = np.cos(th), np.sin(th)
        d = ellipse_distance(c * ox + s * oy, -s * ox + c * oy, a, b)
        np.minimum(out[i0:i1, j0:j1], d, out=out[i0:i1, j0:j1])
    return out


@register
class DCPlanner(MPCPlanner):
    """MPC with circle-distance constraints as its barrier; the rest is MPC-FMCBF's."""

    name = "mpc-dc"
    Params = DCParams

    def build_barrier(self, known: KnownMap) -> BarrierField:
        g, p = self.grid, self.params
        ellipse = p.dc_shape == "ellipse"
        self.circles = (obstacle_ellipses if ellipse else obstacle_circles)(known.occ, g, p.tile)
        if not len(self.circles):
            diag = float(np.hypot(*g.shape) * g.res)
            return BarrierField(g, np.ones(g.shape), p.d_clip or p.alpha_clip * diag)
        if p.d_clip is not None:
            d_clip = p.d_clip
        else:  # the FMM barrier's band, from the same known map
            d_clip = p.alpha_clip * max_distance(seed_phi(known.occ, known.raster.sd, g.res),
                                                 g.res)
        if ellipse:
            d = ellipses_distance(self.circles, g, d_clip)
        else:
            d = circle_distance(self.circles, g, d_clip, compiled=p.kernel == "numba")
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

