"""Compiled exact distance from a short polyline to a few boundary segments (numba,
`cache=True`), in GEOS's arithmetic: `Distance::segmentToSegment` over every pair, each
a minimum of `Distance::pointToSegment` unless the segments cross (distance 0). So the
value equals shapely's `distance` of the same linestrings (tests/planner/world/test_clearance.py
checks it to 1e-12 m over whole runs). And the signed distance of timed points to moving
circles, `circles_distance`, as numpy computes it (the same bits). Imported on first use
by planner/world/clearance.py.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def _point_segment(px, py, ax, ay, bx, by):  # GEOS Distance::pointToSegment
    if ax == bx and ay == by:
        return math.sqrt((px - ax) * (px - ax) + (py - ay) * (py - ay))
    len2 = (bx - ax) * (bx - ax) + (by - ay) * (by - ay)
    r = ((px - ax) * (bx - ax) + (py - ay) * (by - ay)) / len2
    if r <= 0.0:
        return math.sqrt((px - ax) * (px - ax) + (py - ay) * (py - ay))
    if r >= 1.0:
        return math.sqrt((px - bx) * (px - bx) + (py - by) * (py - by))
    s = ((ay - py) * (bx - ax) - (ax - px) * (by - ay)) / len2
    return abs(s) * math.sqrt(len2)


def _segment_segment(ax, ay, bx, by, cx, cy, dx, dy):  # GEOS Distance::segmentToSegment
    if ax == bx and ay == by:
        return _point_segment(ax, ay, cx, cy, dx, dy)
    if cx == dx and cy == dy:
        return _point_segment(dx, dy, ax, ay, bx, by)
    crossing = False
    if not (max(ax, bx) < min(cx, dx) or min(ax, bx) > max(cx, dx)
            or max(ay, by) < min(cy, dy) or min(ay, by) > max(cy, dy)):
        denom = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
        if denom != 0:
            r = ((ay - cy) * (dx - cx) - (ax - cx) * (dy - cy)) / denom
            s = ((ay - cy) * (bx - ax) - (ax - cx) * (by - ay)) / denom
            crossing = not (r < 0 or r > 1 or s < 0 or s > 1)
    if crossing:
        return 0.0
    return min(_point_segment(ax, ay, cx, cy, dx, dy),
               min(_point_segment(bx, by, cx, cy, dx, dy),
                   min(_point_segment(cx, cy, ax, ay, bx, by),
                       _point_segment(dx, dy, ax, ay, bx, by))))


def polyline_distance(xy, segs, idx):
    """min over the polyline's segments (points, for one point) and segs[idx] (k, 4).
    A segment whose bounding box lies farther than the best so far (plus PRUNE_SLACK,
    far above the rounding of either distance) from the polyline's (or its segment's)
    cannot be the nearest and is skipped: the same minimum, to the bit."""
    best = math.inf
    m = xy.shape[0]
    x_lo = x_hi = xy[0, 0]
    y_lo = y_hi = xy[0, 1]
    for i in range(1, m):
        x_lo = min(x_lo, xy[i, 0])
        x_hi = max(x_hi, xy[i, 0])
        y_lo = min(y_lo, xy[i, 1])
        y_hi = max(y_hi, xy[i, 1])
    for j in range(idx.shape[0]):
        s = segs[idx[j]]
        if _box_gap2(x_lo, x_hi, y_lo, y_hi, s[0], s[1], s[2], s[3]) > _reach2(best):
            continue
        if m == 1:
            d = _point_segment(xy[0, 0], xy[0, 1], s[0], s[1], s[2], s[3])
            best = min(best, d)
            continue
        for i in range(m - 1):
            if _box_gap2(min(xy[i, 0], xy[i + 1, 0]), max(xy[i, 0], xy[i + 1, 0]),
                         min(xy[i, 1], xy[i + 1, 1]), max(xy[i, 1], xy[i + 1, 1]),
                         s[0], s[1], s[2], s[3]) > _reach2(best):
                continue
            d = _segment_segment(xy[i, 0], xy[i, 1], xy[i + 1, 0], xy[i + 1, 1],
                                 s[0], s[1], s[2], s[3])
            best = min(best, d)
    return best


PRUNE_SLACK = 1e-9  # m: a skipped segment's computed distance exceeds the best by more


def _reach2(best):  # the squared gap beyond which a segment cannot beat `best`
    r = best + PRUNE_SLACK
    return r * r


def _box_gap2(x_lo, x_hi, y_lo, y_hi, ax, ay, bx, by):
    """Squared distance between a box and segment (a, b)'s bounding box (0 overlapping):
    a lower bound of their points' distance."""
    gx = max(0.0, max(min(ax, bx) - x_hi, x_lo - max(ax, bx)))
    gy = max(0.0, max(min(ay, by) - y_hi, y_lo - max(ay, by)))
    return gx * gx + gy * gy


def bucket_span(xy, bucket):
    """The bucket indices (ix0, ix1, iy0, iy1) of the polyline's bounding box:
    floor(min x / bucket) .. floor(max x / bucket), the same for y."""
    x_lo = x_hi = xy[0, 0]
    y_lo = y_hi = xy[0, 1]
    for i in range(1, xy.shape[0]):
        x_lo = min(x_lo, xy[i, 0])
        x_hi = max(x_hi, xy[i, 0])
        y_lo = min(y_lo, xy[i, 1])
        y_hi = max(y_hi, xy[i, 1])
    return (math.floor(x_lo / bucket), math.floor(x_hi / bucket),
            math.floor(y_lo / bucket), math.floor(y_hi / bucket))


def circles_distance(xy, t, circles):
    """min over circles (k, 5) [vx, vy, cx, cy, radius] moving at (vx, vy) and over the
    points xy (n, 2) at times t (n,) of the signed distance, as
    `geometry.MovingObstacle.signed_distance` computes it (libm's hypot, as numpy's)."""
    best = math.inf
    for j in range(circles.shape[0]):
        vx, vy, cx, cy, rad = circles[j, 0], circles[j, 1], circles[j, 2], circles[j, 3], \
            circles[j, 4]
        for i in range(xy.shape[0]):
            px = xy[i, 0] - vx * t[i]  # the point in the circle's t = 0 frame
            py = xy[i, 1] - vy * t[i]
            best = min(best, math.hypot(px - cx, py - cy) - rad)
    return best


_point_segment = njit(cache=True, inline="always")(_point_segment)
_segment_segment = njit(cache=True, inline="always")(_segment_segment)
_reach2 = njit(cache=True, inline="always")(_reach2)
_box_gap2 = njit(cache=True, inline="always")(_box_gap2)
polyline_distance = njit(cache=True)(polyline_distance)
circles_distance = njit(cache=True)(circles_distance)
bucket_span = njit(cache=True)(bucket_span)


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels on a tiny problem."""
    polyline_distance(np.zeros((2, 2)), np.array([[0.0, 1.0, 1.0, 1.0]]),
                      np.zeros(1, np.int64))
    circles_distance(np.zeros((2, 2)), np.zeros(2), np.ones((1, 5)))
    bucket_span(np.zeros((2, 2)), 4.0)
