"""Exact clearance of a short polyline from the static obstacles, without a shapely
call per step.

The plane is cut into square buckets of `BUCKET` metres (4 m: fewer first-visit fills
than 2 m for a few more candidates, measured), each filled on its first visit (two
shapely calls) with:
  - `d_c`, the exact distance from its centre to the obstacle boundary, and the
    candidate segments: those within d_c + 2 r of the centre (r the half-diagonal).
    For any point p of the bucket the nearest boundary segment s* has
    dist(p, s*) <= d_c + r, so dist(centre, s*) <= d_c + 2 r: s* is a candidate.
  - its side: when d_c > r no boundary crosses the bucket, so every point of it lies
    on the centre's side (water, or strictly inside an obstacle).
A polyline's exact distance is then the minimum over the candidates of the buckets its
bounding box touches (planner/_clearance_kernel.py, GEOS's segment arithmetic); whether
it enters an obstacle follows from the side of its first point's bucket when the
distance is positive (a path that never touches the boundary stays on one side), and
from shapely's `contains_xy` on its points otherwise. Equal to
`StaticGeometry.polyline_distance` and `inside(...).any()` (tests/core/test_clearance.py);
without numba, those shapely calls are used directly.
"""

from __future__ import annotations

import math
from importlib.util import find_spec

import numpy as np

from planner.geometry import StaticGeometry

BUCKET = 4.0  # m: a planner step (u_max dt = 0.2 m) mostly stays in one bucket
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
        if self._kernel is None:
            from planner import _clearance_kernel

            self._kernel = _clearance_kernel.polyline_distance
        b = self.bucket
        xs, ys = xy[:, 0], xy[:, 1]
        ix0, ix1 = math.floor(xs.min() / b), math.floor(xs.max() / b)
        iy0, iy1 = math.floor(ys.min() / b), math.floor(ys.max() / b)
        if ix0 == ix1 and iy0 == iy1:
            idx, _ = self._cell((ix0, iy0))
        else:
            idx = np.unique(np.concatenate([self._cell((i, j))[0] for i in range(ix0, ix1 + 1)
                                            for j in range(iy0, iy1 + 1)]))
        d = float(self._kernel(np.ascontiguousarray(xy, float), self._segs, idx))
        side = self._cell((math.floor(xs[0] / b), math.floor(ys[0] / b)))[1]
        if d > 0 and side != MIXED:
            return d, side == SOLID
        return d, bool(self.geometry.inside(xs, ys).any())


def static_clearance(geometry: StaticGeometry):
    """A `StaticClearance` for the geometry, or None (empty, or numba not installed:
    the caller uses the geometry's shapely calls)."""
    if geometry.empty or find_spec("numba") is None:
        return None
    return StaticClearance(geometry)
