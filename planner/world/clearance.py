"""Exact clearance of a short polyline from the static obstacles, without a shapely
call per step (and from the moving ones, `MovingClearance`).

The plane is cut into square buckets of `BUCKET` metres (8 m: since the kernel skips
segments by their bounding box, fewer first-visit fills outweigh the extra candidates;
7.8 -> 5.2 us a step on narrow-waterway, 16.7 -> 7.9 on coastal against 4 m, measured),
each filled on its first visit (two shapely calls) with:
  - `d_c`, the exact distance from its centre to the obstacle boundary, and the
    candidate segments: those within d_c + 2 r of the centre (r the half-diagonal).
    For any point p of the bucket the nearest boundary segment s* has
    dist(p, s*) <= d_c + r, so dist(centre, s*) <= d_c + 2 r: s* is a candidate.
  - its side: when d_c > r no boundary crosses the bucket, so every point of it lies
    on the centre's side (water, or strictly inside an obstacle).
A polyline's exact distance is then the minimum over the candidates of the buckets its
bounding box touches (planner/world/_clearance_kernel.py, GEOS's segment arithmetic); whether
it enters an obstacle follows from the side of its first point's bucket when the
distance is positive (a path that never touches the boundary stays on one side; and
when it starts where the last polyline, clear of the boundary, ended, on that one's
side), and from shapely's `contains_xy` on its points otherwise. Equal to
`StaticGeometry.polyline_distance` and `inside(...).any()` (tests/planner/world/test_clearance.py);
without numba, those shapely calls are used directly.
"""

from __future__ import annotations

import math
from importlib.util import find_spec

import numpy as np

from planner import kernels
from planner.world.geometry import StaticGeometry

BUCKET = 8.0  # m: a planner step (u_max dt = 0.2 m) mostly stays in one bucket
WATER, SOLID, MIXED = 0, 1, 2


class StaticClearance:
    """`polyline(xy) -> (distance, hit)` for one `StaticGeometry` (not empty)."""

    def __init__(self, geometry: StaticGeometry, bucket: float = BUCKET):
        self.geometry = geometry
        self.bucket = bucket
        self._half = bucket * math.sqrt(0.5)
        self._segs = geometry.segment_coords()
        self._cells: dict[tuple[int, int], tuple[np.ndarray, int]] = {}
        self._kernel = None
        self._span = None
        self._last: tuple | None = None  # ((x, y) the last polyline ended at, its side)

    def _cell(self, key: tuple[int, int]) -> tuple[np.ndarray, int]:
        hit = self._cells.get(key)
        if hit is not None:
            return hit
        g, b = self.geometry, self.bucket
        cx, cy = (key[0] + 0.5) * b, (key[1] + 0.5) * b
        d_c = float(g.boundary_distance(np.array([cx]), np.array([cy]))[0])
        reach = (d_c + 2 * self._half) * (1 + 1e-9) + 1e-9  # rounding slack: a superset
        idx = g.segments_within(cx, cy, reach)
        side = MIXED
        if d_c > self._half:
            side = SOLID if bool(g.inside(np.array([cx]), np.array([cy]))[0]) else WATER
        hit = (np.ascontiguousarray(idx), side)
        self._cells[key] = hit
        return hit

    def polyline(self, xy: np.ndarray) -> tuple[float, bool]:
        """Exact distance (m) from the polyline (n, 2) to the obstacle boundary, and
        whether a point of it lies strictly inside an obstacle."""
        if len(xy) == 1:  # the start's clearance: shapely, so numba loads at the first step
            g = self.geometry
            return (float(g.boundary_distance(xy[:, 0], xy[:, 1])[0]),
                    bool(g.inside(xy[:, 0], xy[:, 1])[0]))
        k = kernels.module("planner.world._clearance_kernel")  # compiled, or its Python
        self._kernel, self._span = k.polyline_distance, k.bucket_span
        b = self.bucket
        xy = np.ascontiguousarray(xy, float)
        ix0, ix1, iy0, iy1 = self._span(xy, b)
        if ix0 == ix1 and iy0 == iy1:
            idx, _ = self._cell((ix0, iy0))
        else:
            idx = np.unique(np.concatenate([self._cell((i, j))[0] for i in range(ix0, ix1 + 1)
                                            for j in range(iy0, iy1 + 1)]))
        d = float(self._kernel(xy, self._segs, idx))
        if not d > 0:
            self._last = None
            return d, bool(self.geometry.inside(xy[:, 0], xy[:, 1]).any())
        first = (float(xy[0, 0]), float(xy[0, 1]))
        if self._last is not None and self._last[0] == first:
            side = self._last[1]  # where the last polyline ended: its side is known
        else:
            side = self._cell((math.floor(first[0] / b), math.floor(first[1] / b)))[1]
        if side == MIXED:
            side = SOLID if self.geometry.inside(xy[:, 0], xy[:, 1]).any() else WATER
        # clear of the boundary, the whole polyline, its last point too, is on one side
        self._last = ((float(xy[-1, 0]), float(xy[-1, 1])), side)
        return d, side == SOLID


class MovingClearance:
    """`distance(xy, t)`: the lowest exact signed distance (m) of a short polyline's
    points (n, 2) at times t (n,) to the moving obstacles, as the minimum of
    `MovingObstacle.signed_distance` over them: circles in one compiled call
    (planner/world/_clearance_kernel.py `circles_distance`, the same bits), other shapes and
    single points through `signed_distance`; inf without movers."""

    def __init__(self, movers: list):
        compiled = find_spec("numba") is not None
        self.movers = movers
        self._circles = np.array([(*m.velocity, *m.circle) for m in movers
                                  if compiled and m.circle is not None], float).reshape(-1, 5)
        self._others = [m for m in movers if not compiled or m.circle is None]
        self._kernel = None

    def distance(self, xy: np.ndarray, t: np.ndarray) -> float:
        if not self.movers:
            return math.inf
        if len(xy) == 1 or not len(self._circles):  # one point: no numba at start-up
            return min((float(m.signed_distance(xy[:, 0], xy[:, 1], t).min())
                        for m in self.movers), default=math.inf)
        self._kernel = kernels.module("planner.world._clearance_kernel").circles_distance
        best = self._kernel(np.ascontiguousarray(xy, float), np.ascontiguousarray(t, float),
                            self._circles)
        for m in self._others:
            best = min(best, float(m.signed_distance(xy[:, 0], xy[:, 1], t).min()))
        return best


def static_clearance(geometry: StaticGeometry):
    """A `StaticClearance` for the geometry, or None (empty, or numba not installed:
    the caller uses the geometry's shapely calls)."""
    if geometry.empty or find_spec("numba") is None:
        return None
    return StaticClearance(geometry)
