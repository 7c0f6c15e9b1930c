"""The arrival time T_C updated after a sonar scan instead of re-marched on the whole map
(method page, section 3; issue 11): only the nodes whose T rises are marched again
(`_fmm_kernel.remarch`), then the full function's finish where they changed
(`_fmm_finish.finish_changed`, equal to the whole-map finish to the bit). The barrier
h's counterpart is `incremental.py`.

Lazy (`IncrementalArrival(lazy=True)`, `MPCParams.arrival_lazy`): the re-march stops as
soon as T is final at every node the planner can read this step (the read set: the
nodes within `read_cells` of the vehicle) and the rest is a paused march, resumed by the
next scan or by `ensure` when the vehicle comes near it. The map it returns is a
`PartialArrival`: final on the read set, and `complete()` finishes the march on a copy.
"""

from __future__ import annotations

import math
from importlib.util import find_spec

import numpy as np

from planner import kernels
from planner.fields.arrival_time import (
    EXTEND_CELLS,
    ArrivalTime,
    finish_arrival,
    march_arrival,
)
from planner.fields.incremental import MARGIN_CELLS
from planner.world.grid import Grid

READ_MARGIN_CELLS = EXTEND_CELLS + 2
"""Cells of the read set beyond the horizon's reach: the bilinear stencil and
`descent_at`'s one cell (2), and the finish's continuation into the obstacles, which reads
the bare times up to EXTEND_CELLS further."""


def _k(name: str, *attrs: str):
    """Attributes of a kernel module: compiled, or its Python (planner/kernels.py)."""
    m = kernels.module(name)
    out = tuple(getattr(m, a) for a in attrs)
    return out[0] if len(out) == 1 else out


def read_cells(grid: Grid, reach: float) -> int:
    """Half-width in cells of the read set of a vehicle that moves at most `reach` metres
    over the horizon."""
    return int(math.ceil(reach / grid.res)) + READ_MARGIN_CELLS


def unreachable_bound(shape: tuple[int, int], res: float) -> float:
    """The lazy map's unreachable value, larger than every reachable time without the
    whole map's largest one: a fast-marching time with unit speed does not exceed the
    4-neighbour path through every node (ny nx cells), plus finish_arrival's margin."""
    ny, nx = shape
    return (ny * nx + 2.0 * (ny + nx)) * res


class PartialArrival(ArrivalTime):
    """A lazy re-march's T_C: final at the nodes the planner reads (the read set of the
    update or `ensure` that made it), stale beyond; `complete()` is the whole map."""

    def __init__(self, grid: Grid, T: np.ndarray, unreachable_value: float,
                 source: IncrementalArrival, generation: int):
        super().__init__(grid, T, unreachable_value)
        self._source = source
        self._generation = generation

    def complete(self) -> ArrivalTime:
        return self._source.completed(self._generation)

    @property
    def descent(self) -> tuple[np.ndarray, np.ndarray]:
        return self.complete().descent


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

    `lazy`: `update(blocked, at=(x, y, reach))` stops the re-march once T is final within
    `read_cells(grid, reach)` of (x, y), `ensure(x, y, reach)` resumes it when the vehicle
    has moved to nodes still open, `completed()` finishes it on a copy (never on this
    state: a run must not depend on whether someone looked at its field). The lazy map's
    unreachable value is `unreachable_bound` (the largest time is not known).
    """

    def __init__(self, grid: Grid, goal: tuple[float, float], phi_goal: np.ndarray,
                 order: int = 2, lazy: bool = False, extend_cells: int = EXTEND_CELLS):
        self.grid = grid
        self.cells = extend_cells  # the continuation's depth (0: T_C masked in obstacles)
        self.goal = goal
        self.phi_goal = phi_goal
        self.order = order
        self.lazy = lazy and find_spec("numba") is not None
        self._near_goal = phi_goal < (2 + MARGIN_CELLS) * grid.res
        self._blocked: np.ndarray | None = None
        self._T: np.ndarray | None = None  # bare march, +inf where not reached
        self.last_mode = "full"
        self.last_marched = 0
        self._last: ArrivalTime | None = None
        self._work = None  # the re-march's work arrays, kept between scans
        self._top: float | None = None  # the largest finite bare time, kept between scans
        self._phi_flat = np.ascontiguousarray(phi_goal, float).ravel()
        self._generation = 0  # bumped by every update that changes the map
        self._completed: tuple[int, ArrivalTime] | None = None
        self.resumed = 0  # ensure calls that marched (stats)

    def update(self, blocked: np.ndarray, at: tuple[float, float, float] | None = None
               ) -> ArrivalTime:
        """T_C after the scan that made `blocked`; lazy, `at` = (x, y, reach) of the
        vehicle (required)."""
        if self.lazy and at is None:
            raise ValueError("IncrementalArrival(lazy=True).update needs at=(x, y, reach)")
        b0 = self._blocked
        if b0 is None or b0.shape != blocked.shape or find_spec("numba") is None:
            return self._full(blocked)
        mark_near, newly_blocked = _k("planner.fields._fmm_finish", "mark_near", "newly_blocked")
        remarch = _k("planner.fields._fmm_kernel", "remarch")

        ny, nx = blocked.shape
        w = self._work
        count = newly_blocked(b0.ravel(), np.ascontiguousarray(blocked).ravel(),
                              self._near_goal.ravel(), w.todo)
        if count < 0:  # a node removed, or one near the goal disc (its seed changes)
            return self._full(blocked)
        if not count:
            return self.ensure(*at) if self.lazy else self._last
        new = w.todo[:count].copy()
        mark_near(new, ny, nx, self.cells, w.near)
        self.last_marched, nc = remarch(
            self._T, b0.ravel(), new, ny, nx, self.grid.res, self.order == 2, w,
            box=self._box(*at) if self.lazy else None)
        if self.last_marched < 0:  # the kernel's heap ran full: march afresh
            return self._full(blocked)
        self.last_mode = "window"
        self._generation += 1
        return self._finish_changed(blocked, self._work.touched[:nc])

    def ensure(self, x: float, y: float, reach: float) -> ArrivalTime:
        """The map with T final within `read_cells(grid, reach)` of (x, y): the paused
        march resumed until no node there is open (lazy; otherwise the last map)."""
        w = self._work
        if not self.lazy or self._last is None or w is None or not w.nu:
            return self._last
        box_state, remarch = _k("planner.fields._fmm_kernel", "box_state", "remarch")

        box = self._box(x, y, reach)
        if box_state(self._T, w.st, self.grid.shape[1], box)[0] == 0:
            return self._last
        ny, nx = self.grid.shape
        _, nc = remarch(self._T, self._blocked.ravel(), np.empty(0, np.int64), ny, nx,
                        self.grid.res, self.order == 2, w, box=box)
        self.resumed += 1
        return self._finish_changed(self._blocked, w.touched[:nc])

    def completed(self, generation: int | None = None) -> ArrivalTime:
        """The whole map final: the paused march finished on a copy of the lazy state
        (this state untouched), with finish_arrival's own unreachable value; cached per
        update. `generation`: the update a PartialArrival came from (it must be the last:
        the paused march it needs has moved on after a later scan)."""
        if generation is not None and generation != self._generation:
            raise ValueError("PartialArrival.complete: the field is from an earlier scan; "
                             "complete the planner's current one")
        if self._completed is not None and self._completed[0] == self._generation:
            return self._completed[1]
        finite_max = _k("planner.fields._fmm_finish", "finite_max")
        remarch = _k("planner.fields._fmm_kernel", "remarch")

        g, w = self.grid, self._work
        ny, nx = g.shape
        T, c = self._T.copy(), w.copy()
        _, nc = remarch(T, self._blocked.ravel(), np.empty(0, np.int64), ny, nx, g.res,
                        self.order == 2, c, box=np.array([0, ny - 1, 0, nx - 1]))
        # the finish where the march went on, as an eager update's (to the bit)
        full = self._finish_eager(T, c, c.touched[:nc], finite_max(T))
        self._completed = (self._generation, full)
        return full

    def _box(self, x: float, y: float, reach: float) -> np.ndarray:
        """The read set (iy0, iy1, ix0, ix1) around (x, y), never empty (a point off the
        grid reads its border: the look-ups are clamped)."""
        g = self.grid
        ny, nx = g.shape
        c = read_cells(g, reach)
        fx = min(max((x - g.x0) / g.res, 0.0), nx - 1.0)
        fy = min(max((y - g.y0) / g.res, 0.0), ny - 1.0)
        return np.array([max(0, math.floor(fy) - c), min(ny - 1, math.ceil(fy) + c),
                         max(0, math.floor(fx) - c), min(nx - 1, math.ceil(fx) + c)],
                        np.int64)

    def _full(self, blocked: np.ndarray) -> ArrivalTime:
        raw = march_arrival(blocked, self.grid, self.phi_goal, self.order)
        self._T = np.where(np.isfinite(raw), raw, np.inf).ravel()
        self.last_mode = "full"
        self.last_marched = raw.size
        self._blocked = np.ascontiguousarray(blocked).copy()  # updated in place
        self._top = None
        self._generation += 1
        if find_spec("numba") is not None:
            mark_near = _k("planner.fields._fmm_finish", "mark_near")
            Work = _k("planner.fields._fmm_kernel", "Work")

            if self._work is None:
                self._work = Work(raw.size)
            self._work.clear_paused()
            self._work.near[:] = 0
            mark_near(np.flatnonzero(blocked), *blocked.shape, self.cells,
                      self._work.near)
        if self.lazy:
            full = finish_arrival(raw, blocked, self.grid, self.goal, self.phi_goal,
                                  unreachable_bound(blocked.shape, self.grid.res), self.cells)
            self._last = self._partial(full.T, full.unreachable_value)
        else:
            self._last = finish_arrival(raw, blocked, self.grid, self.goal, self.phi_goal,
                                        extend_cells=self.cells)
        return self._last

    def _partial(self, T: np.ndarray, unreachable: float) -> PartialArrival:
        return PartialArrival(self.grid, T, unreachable, self, self._generation)

    def _finish_changed(self, blocked: np.ndarray, changed: np.ndarray) -> ArrivalTime:
        """`finish_arrival` where the march changed (planner/fields/_fmm_finish.py,
        `finish_changed`: the changed nodes and the obstacle nodes within EXTEND_CELLS of
        them), with the map-wide unreachable value; the full finish where the largest
        time may be the goal disc's own. Lazy: with `unreachable_bound`, no largest time."""
        if self.lazy:
            unreachable = unreachable_bound(blocked.shape, self.grid.res)
            self._last = self._partial(self._finish_onto(self._T, self._work, changed,
                                                         unreachable), unreachable)
            return self._last
        changed_max, finite_max = _k("planner.fields._fmm_finish", "changed_max", "finite_max")

        top = (finite_max(self._T) if self._top is None
               else changed_max(self._T, changed, self._work.told, self._top))
        self._top = top
        self._last = self._finish_eager(self._T, self._work, changed, top)
        return self._last

    def _finish_eager(self, T: np.ndarray, w, changed: np.ndarray, top: float
                      ) -> ArrivalTime:
        """The eager map from the bare times T (work arrays `w`) after the `changed` nodes
        moved, `top` their largest finite value: finish_arrival's unreachable value, the
        whole-map finish where the largest time may be the goal disc's own."""
        g = self.grid
        ny, nx = g.shape
        r_goal = 2 * g.res
        if top <= 2 * r_goal:
            raw = np.where(np.isfinite(T), T, np.nan).reshape(g.shape)
            return finish_arrival(raw, self._blocked, g, self.goal, self.phi_goal,
                                  extend_cells=self.cells)
        unreachable = top + r_goal + 2.0 * (ny + nx) * g.res  # as finish_arrival's
        return ArrivalTime(g, self._finish_onto(T, w, changed, unreachable),
                           float(unreachable))

    def _finish_onto(self, T: np.ndarray, w, changed: np.ndarray, unreachable: float
                     ) -> np.ndarray:
        """A copy of the last map (frame snapshots keep theirs) with finish_arrival's
        values written at the changed nodes and the obstacle nodes near them."""
        finish_changed = _k("planner.fields._fmm_finish", "finish_changed")

        g = self.grid
        ny, nx = g.shape
        out = self._last.T.copy()
        finish_changed(T, self._blocked.ravel(), self._phi_flat, changed, ny, nx, g.res,
                       2 * g.res, self.cells, out.ravel(), self._last.unreachable_value,
                       unreachable, w.near, w.mark, w.todo)
        return out
