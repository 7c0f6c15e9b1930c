"""The arrival time T_C updated after a sonar scan instead of re-marched on the whole map
(method page, section 3; issue 11): only the nodes whose T rises are marched again
(`_fmm_kernel.remarch`), then the full function's finish where they changed
(`_fmm_kernel.finish_changed`, equal to the whole-map finish to the bit). The barrier
h's counterpart is `incremental.py`.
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
from planner.fields.incremental import MARGIN_CELLS
from planner.grid import Grid


class IncrementalArrival:
    """`arrival_time` of a growing known map: after a scan only the nodes whose T rises
    are marched again (planner/fields/_fmm_kernel.py: found lazily inside the new nodes'
    shadow, the wave stops where T comes back to its old value), then the same finish as
    the full function (goal disc, continuation into obstacles, unreachable) at the changed
    nodes and the obstacle nodes within EXTEND_CELLS of them. Each update returns a new
    ArrivalTime (a copy of the last one's T, changed there): frame snapshots keep theirs.

    Full march (`march_arrival`) on the first call, when a node is removed, when a new
    node lies near the goal disc (its seed would change), when the kernel's heap runs
    full, and without numba.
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
        self._top: float | None = None  # the largest finite bare time, kept between scans
        self._phi_flat = np.ascontiguousarray(phi_goal, float).ravel()

    def update(self, blocked: np.ndarray) -> ArrivalTime:
        b0 = self._blocked
        if b0 is None or b0.shape != blocked.shape or find_spec("numba") is None:
            return self._full(blocked)
        from planner.fields._fmm_kernel import mark_near, newly_blocked, remarch

        ny, nx = blocked.shape
        w = self._work
        count = newly_blocked(b0.ravel(), np.ascontiguousarray(blocked).ravel(),
                              self._near_goal.ravel(), w.todo)
        if count < 0:  # a node removed, or one near the goal disc (its seed changes)
            return self._full(blocked)
        if not count:
            return self._last
        new = w.todo[:count].copy()
        mark_near(new, ny, nx, EXTEND_CELLS, w.near)
        self.last_marched, nc = remarch(
            self._T, b0.ravel(), new, ny, nx, self.grid.res, self.order == 2, w)
        if self.last_marched < 0:  # the kernel's heap ran full: march afresh
            return self._full(blocked)
        self.last_mode = "window"
        return self._finish_changed(blocked, self._work.touched[:nc])

    def _full(self, blocked: np.ndarray) -> ArrivalTime:
        raw = march_arrival(blocked, self.grid, self.phi_goal, self.order)
        self._T = np.where(np.isfinite(raw), raw, np.inf).ravel()
        self.last_mode = "full"
        self.last_marched = raw.size
        self._blocked = np.ascontiguousarray(blocked).copy()  # updated in place
        self._top = None
        if find_spec("numba") is not None:
            from planner.fields._fmm_kernel import Work, mark_near

            if self._work is None:
                self._work = Work(raw.size)
            self._work.near[:] = 0
            mark_near(np.flatnonzero(blocked), *blocked.shape, EXTEND_CELLS,
                      self._work.near)
        self._last = finish_arrival(raw, blocked, self.grid, self.goal, self.phi_goal)
        return self._last

    def _finish_changed(self, blocked: np.ndarray, changed: np.ndarray) -> ArrivalTime:
        """`finish_arrival` where the march changed (planner/fields/_fmm_kernel.py,
        `finish_changed`: the changed nodes and the obstacle nodes within EXTEND_CELLS of
        them), with the map-wide unreachable value; the full finish where the largest
        time may be the goal disc's own."""
        from planner.fields._fmm_kernel import changed_max, finish_changed, finite_max

        g = self.grid
        w = self._work
        top = (finite_max(self._T) if self._top is None
               else changed_max(self._T, changed, w.told, self._top))
        self._top = top
        r_goal = 2 * g.res
        if top <= 2 * r_goal:  # the largest time may be the goal disc's own: full finish
            return self._finish_full(blocked)
        ny, nx = blocked.shape
        unreachable = top + r_goal + 2.0 * (ny + nx) * g.res  # as finish_arrival's
        out = self._last.T.copy()  # the previous map stays as it was (frame snapshots)
        finish_changed(self._T, self._blocked.ravel(), self._phi_flat, changed, ny, nx,
                       g.res, r_goal, EXTEND_CELLS, out.ravel(), self._last.unreachable_value,
                       unreachable, w.near, w.mark, w.todo)
        self._last = ArrivalTime(g, out, float(unreachable))
        return self._last

    def _finish_full(self, blocked: np.ndarray) -> ArrivalTime:
        raw = np.where(np.isfinite(self._T), self._T, np.nan).reshape(blocked.shape)
        self._last = finish_arrival(raw, blocked, self.grid, self.goal, self.phi_goal)
        return self._last
