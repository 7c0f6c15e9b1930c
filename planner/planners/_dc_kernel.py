"""MPC-DC's circle distance field in one compiled loop (numba, `cache=True`).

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
