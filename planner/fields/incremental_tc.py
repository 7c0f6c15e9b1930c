"""The arrival time T_C updated after a sonar scan instead of re-marched on the whole map
(method page, section 3; issue 11): only the nodes whose T rises are marched again
(`_fmm_kernel.remarch`), then the full function's finish on their window. The barrier h's
counterpart is `incremental.py`.
"""

from __future__ import annotations

from importlib.util import find_spec

import numpy as np

from planner.fields.arrival_time import (
    EXTEND_CELLS,
    ArrivalTime,
    finish_arrival,
    march_arrival,
)
from planner.fields.incremental import MARGIN_CELLS, _window
from planner.grid import Grid


class IncrementalArrival:
    """`arrival_time` of a growing known map: after a scan only the nodes whose T rises
    are marched again (planner/fields/_fmm_kernel.py: found lazily inside the new nodes'
    shadow, the wave stops where T comes back to its old value), then the same finish as
    the full function (goal disc, continuation into obstacles, unreachable) on the window
    of the changed nodes.

    Full march (`march_arrival`) on the first call, when a node is removed, when a new
    node lies near the goal disc (its seed would change), and without numba.
    """

    def __init__(self, grid: Grid, goal: tuple[float, float], phi_goal: np.ndarray,
                 order: int = 2):
        self.grid = grid
        self.goal = goal
        self.phi_goal = phi_goal
        self.order = order
        self._near_goal = phi_goal < (2 + MARGIN_CELLS) * grid.res
        self._blocked: np.ndarray | None = None
        self._T: np.ndarray | None = None  # bare march, +inf where not reached
        self.last_mode = "full"
        self.last_marched = 0
        self._last: ArrivalTime | None = None
        self._work = None  # the re-march's work arrays, kept between scans

    def update(self, blocked: np.ndarray) -> ArrivalTime:
        b0 = self._blocked
        if (b0 is None or b0.shape != blocked.shape or (b0 & ~blocked).any()
                or (blocked & ~b0 & self._near_goal).any() or find_spec("numba") is None):
            return self._full(blocked)
        from planner.fields._fmm_kernel import Work, remarch

        new = np.flatnonzero(blocked & ~b0)
        self._blocked = blocked.copy()
        if not new.size:
            return self._last
        ny, nx = blocked.shape
        if self._work is None:
            self._work = Work(ny * nx)
        self.last_marched, _, r0, r1, c0, c1 = remarch(
            self._T, blocked.ravel(), new, ny, nx, self.grid.res, self.order == 2,
            self._work)
        if self.last_marched < 0:  # the kernel's heap ran full: march afresh
            return self._full(blocked)
        self.last_mode = "window"
        return self._finish_window(blocked, r0, r1, c0, c1)

    def _full(self, blocked: np.ndarray) -> ArrivalTime:
        raw = march_arrival(blocked, self.grid, self.phi_goal, self.order)
        self._T = np.where(np.isfinite(raw), raw, np.inf).ravel()
        self.last_mode = "full"
        self.last_marched = raw.size
        self._blocked = blocked.copy()
        self._last = finish_arrival(raw, blocked, self.grid, self.goal, self.phi_goal)
        return self._last

    def _finish_window(self, blocked: np.ndarray, r0: int, r1: int, c0: int, c1: int
                       ) -> ArrivalTime:
        """`finish_arrival` where the march changed: on a window around the re-marched
        nodes (its continuation into obstacles reaches EXTEND_CELLS), with the map-wide
        unreachable value; the full finish where a window cannot say."""
        from planner.fields._fmm_kernel import finite_max, replace_value

        g = self.grid
        T = self._T.reshape(blocked.shape)
        r_goal = 2 * g.res
        top = finite_max(self._T)
        if top <= 2 * r_goal:  # the largest time may be the goal disc's own: full finish
            return self._finish_full(blocked)
        ny, nx = blocked.shape
        unreachable = top + r_goal + 2.0 * (ny + nx) * g.res  # as finish_arrival's
        rows, cols = np.array([r0, r1]), np.array([c0, c1])
        iy, ix = _window(rows, cols, EXTEND_CELLS + 1, blocked.shape)
        wy, wx = _window(rows, cols, 2 * EXTEND_CELLS + 1, blocked.shape)
        raw = np.where(np.isfinite(T[wy, wx]), T[wy, wx], np.nan)
        if not np.isfinite(raw).any():
            return self._finish_full(blocked)
        sub_grid = Grid(raw.shape, g.res, g.x0 + wx.start * g.res, g.y0 + wy.start * g.res)
        part = finish_arrival(raw, blocked[wy, wx], sub_grid, self.goal,
                              self.phi_goal[wy, wx])
        inner = part.T[iy.start - wy.start:iy.stop - wy.start,
                       ix.start - wx.start:ix.stop - wx.start]
        out = self._last.T.copy()
        if self._last.unreachable_value != unreachable:
            replace_value(out.ravel(), self._last.unreachable_value, unreachable)
        out[iy, ix] = np.where(inner == part.unreachable_value, unreachable, inner)
        self._last = ArrivalTime(g, out, float(unreachable))
        return self._last

    def _finish_full(self, blocked: np.ndarray) -> ArrivalTime:
        raw = np.where(np.isfinite(self._T), self._T, np.nan).reshape(blocked.shape)
        self._last = finish_arrival(raw, blocked, self.grid, self.goal, self.phi_goal)
        return self._last
