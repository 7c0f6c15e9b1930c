"""MPC-DC's circle and ellipse distance fields in compiled loops (numba, `cache=True`).

`circle_min` computes what `planner.planners.dc.circle_distance` computes with a band:
min over circles of (|p - c| - radius) at each node within radius + band of a centre
along both axes, inf elsewhere, with the same arithmetic per node (hypot of the
differences, minus the radius), so both give the same field bit for bit. Imported on
first use only (importing numba costs startup time); without numba dc.py keeps numpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def circle_min(circles, ny, nx, x0, y0, res, band):  # pragma: no cover (compiled)
    out = np.full((ny, nx), np.inf)
    for k in range(circles.shape[0]):
        cx, cy, r = circles[k, 0], circles[k, 1], circles[k, 2]
        reach = r + band + res
        i0 = max(0, int(math.floor((cy - reach - y0) / res)))
        i1 = min(ny, int(math.ceil((cy + reach - y0) / res)) + 1)
        j0 = max(0, int(math.floor((cx - reach - x0) / res)))
        j1 = min(nx, int(math.ceil((cx + reach - x0) / res)) + 1)
        for i in range(i0, i1):
            dy = (y0 + i * res) - cy
            for j in range(j0, j1):
                d = math.hypot((x0 + j * res) - cx, dy) - r
                if d < out[i, j]:
                    out[i, j] = d
    return out


@njit(cache=True)
def ellipse_min(ellipses, ny, nx, x0, y0, res, band, equation):  # pragma: no cover
    """What `dc.ellipses_distance` computes (the exact distance outside by 48 bisection
    steps on Eberly's parameter where the lower bound b (q - 1) is below `band`, b (q - 1)
    elsewhere; `equation`: b (q - 1) everywhere), node by node in its arithmetic, so both
    give the same field within rounding (1e-15 m: the bisection is skipped where the lower
    bound already reaches the node's minimum so far, which the exact distance, equal to
    the bound on the minor axis, could lower only by an ulp)."""
    out = np.full((ny, nx), np.inf)
    for k in range(ellipses.shape[0]):
        cx, cy, a, b, th = (ellipses[k, 0], ellipses[k, 1], ellipses[k, 2], ellipses[k, 3],
                            ellipses[k, 4])
        reach = a + band * (a / b if equation else 1.0) + res
        i0 = max(0, int(math.floor((cy - reach - y0) / res)))
        i1 = min(ny, int(math.ceil((cy + reach - y0) / res)) + 1)
        j0 = max(0, int(math.floor((cx - reach - x0) / res)))
        j1 = min(nx, int(math.ceil((cx + reach - x0) / res)) + 1)
        c, s = np.cos(th), np.sin(th)
        for i in range(i0, i1):
            oy = (y0 + i * res) - cy
            for j in range(j0, j1):
                ox = (x0 + j * res) - cx
                px, py = c * ox + s * oy, -s * ox + c * oy
                if equation:
                    d = b * (math.hypot(px / a, py / b) - 1.0)
                else:
                    x, y = abs(px), abs(py)
                    q = math.hypot(x / a, y / b)
                    d = b * (q - 1.0)
                    if q > 1 and d < band and d < out[i, j]:
                        lo, hi = 0.0, math.hypot(a * x, b * y)
                        for _ in range(48):
                            t = 0.5 * (lo + hi)
                            f = (a * x / (t + a * a)) ** 2 + (b * y / (t + b * b)) ** 2 - 1.0
                            if f > 0:
                                lo = t
                            else:
                                hi = t
                        t = 0.5 * (lo + hi)
                        d = math.hypot(x - a * a * x / (t + a * a), y - b * b * y / (t + b * b))
                if d < out[i, j]:
                    out[i, j] = d
    return out
