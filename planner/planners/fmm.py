"""FMM: gradient descent on the arrival-time map T_C from the start (paper section 6,
method page section 5), a geometric path followed at u_max.

T_C is the same fast-marching arrival time the MPC uses (known obstacles masked). The
path steps `step` cells at a time along -grad T_C (bilinear look-up of the unit descent
direction). A step that would not lower T_C (a saddle, or the clamped slope inside an
obstacle) is replaced by the best free 8-neighbour of the nearest node, which always
lowers T_C on reachable water, so the descent cannot stall. Bounded by `max_steps`.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from planner.fields.arrival_time import arrival_time
from planner.planners.base import param, register, typed_params
from planner.planners.geometric import MOVES, GeometricPlanner, PathParams, nearest_free
from planner.sensing.sonar import KnownMap
from planner.world.interp import bilinear


@typed_params
class FMMParams(PathParams):
    """Parameters of the FMM descent (and the shared path-following ones)."""

    step: Annotated[float, param("Descent step.", "cells", gt=0.0, le=2.0)] = 0.5
    max_steps: Annotated[int, param("Cap on descent steps per plan.", ge=1, le=1_000_000)] = 20000
    fmm_order: Annotated[Literal[1, 2], param("Fast-marching order (1 or 2).")] = 2
    smooth: Annotated[bool, param(
        "Line-of-sight smoothing (off: the descent is already any-angle).")] = False


@register
class FMMPlanner(GeometricPlanner):
    """Steepest descent on T_C, replanned when the sonar blocks the rest of the path."""

    name = "fmm"
    Params = FMMParams

    def plan(self, known: KnownMap, x: float, y: float) -> np.ndarray | None:
        p, g = self.params, self.grid
        gx, gy = self.world.goal
        at = arrival_time(known.occ, g, (gx, gy), order=p.fmm_order)
        self.arrival = at
        T, (dx, dy) = at.T, at.descent
        start = nearest_free(known.occ, g, x, y)
        if start is None or T[start] >= at.unreachable_value:
            return None
        ny, nx = T.shape
        h = p.step * g.res
        pts = [(x, y)]
        tx = float(bilinear(T, g, x, y))
        for _ in range(p.max_steps):
            if np.hypot(x - gx, y - gy) <= max(h, g.res):
                break
            vx, vy = float(bilinear(dx, g, x, y)), float(bilinear(dy, g, x, y))
            n = np.hypot(vx, vy)
            nxt = None
            if n > 1e-9:
                cx, cy = x + h * vx / n, y + h * vy / n
                iy, ix = g.index(cx, cy)
                tc = float(bilinear(T, g, cx, cy))
                if tc < tx - 1e-9 and not known.occ[iy, ix]:
                    nxt = (cx, cy, tc)
            if nxt is None:  # discrete steepest descent from the nearest node
                iy, ix = g.index(x, y)
                best = None
                for diy, dix, _s in MOVES:
                    jy, jx = iy + diy, ix + dix
                    if 0 <= jy < ny and 0 <= jx < nx and not known.occ[jy, jx]:
                        if best is None or T[jy, jx] < best[0]:
                            best = (T[jy, jx], jy, jx)
                if best is None or best[0] >= T[iy, ix]:
                    return None
                nxt = (g.x0 + best[2] * g.res, g.y0 + best[1] * g.res, float(best[0]))
            x, y, tx = nxt
            pts.append((x, y))
        else:
            return None
        pts.append((gx, gy))
        path = np.asarray(pts)
        self.raw_length = float(np.hypot(*np.diff(path, axis=0).T).sum())
        return path
