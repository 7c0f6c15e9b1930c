"""The 3D fields updated after a sonar scan instead of recomputed (issue 22): the 2D
classes' method (incremental.py, incremental_tc.py) on the 3D grid, with the 3D kernels
beside the 2D ones (_distance_kernel3d, _max_kernel3d, _fmm_kernel3d, _fmm_finish3d).

Why kernels beside the 2D ones rather than one code path on flat indices with a
neighbour table: the 2D kernels' results are pinned to the bit by the golden
trajectories and to scikit-fmm's 2D march, and their speed by bench_core; the 3D
kernels are the same algorithms with a third axis and a spacing per axis (on a grid one
layer thick they compute what the 2D ones do, tests/planner/fields/test_fields3d.py),
and the 2D hot paths keep their specialised loops.

- `IncrementalBarrier3D.update(occ, sd) -> Barrier3D`: d re-marched only at the nodes no
  farther from a new node than their old |d| (capped at the band) plus SLACK_CELLS,
  max(d) for the paper's band kept exact by the per-node bounds (_max_kernel3d); a full
  recompute when a node is removed, a new raster comes or the band grows.
- `IncrementalArrival3D.update(blocked, at=(x, y, z, reach)) -> Arrival3D`: only the
  nodes whose T rises are marched again, lazily (the march pauses once T is final on the
  read set, the box the step can read: `reach` plus READ_MARGIN_3D cells around the
  vehicle) or eagerly (`lazy=False`); `ensure` resumes a paused march where the vehicle
  has come, `complete()` of the returned map finishes it on a copy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.fields.arrival3d import (
    EXTEND_CELLS_3D,
    READ_MARGIN_3D,
    Arrival3D,
    finish3d,
    goal_phi3d,
    march_arrival3d,
    margin,
    read_box,
    seed_radius,
    unreachable_bound,
)
from planner.fields.barrier3d import Barrier3D, distance_transform3d, fmm_static_barrier3d
from planner.fields.incremental import CHECK_BUDGET, MARGIN_CELLS, PENDING_MAX
from planner.world.grid3d import Grid3D, seed_phi3d

SLACK_CELLS = 3
"""Cells a re-marched node may lie beyond its old |d| from a new node (the 2D march's 6
at 0.5 m cells is 3 m; in 3D the set grows with the slack's shell: over 12 scans of a
seamount at 1 m, 3 cells re-marched 35 % fewer nodes than 6 for h within 3e-4 of the
full march either way, 2 cells 1.6e-3, 1 cell 1e-2, 0 cells 0.93)."""


@dataclass
class _Bounds:
    """max(d)'s per-node bounds (incremental._Bounds with a third axis)."""

    ub: np.ndarray
    seen: np.ndarray
    heap: tuple | None = None
    lag: np.ndarray = field(default_factory=lambda: np.empty((3, 0), np.int64))
    lag_n: int = 0

    @classmethod
    def exact(cls, edt: np.ndarray) -> _Bounds:
        return cls(edt, np.zeros(edt.size, np.int64))

    def add(self, iz: np.ndarray, iy: np.ndarray, ix: np.ndarray) -> None:
        end = self.lag_n + iz.size
        if end > self.lag.shape[1]:
            grown = np.empty((3, max(2 * self.lag.shape[1], end, 1024)), np.int64)
            grown[:, :self.lag_n] = self.lag[:, :self.lag_n]
            self.lag = grown
        self.lag[0, self.lag_n:end] = iz
        self.lag[1, self.lag_n:end] = iy
        self.lag[2, self.lag_n:end] = ix
        self.lag_n = end


@dataclass
class _State:
    occ: np.ndarray
    sd: np.ndarray
    phi: np.ndarray
    top: float
    top_at: int
    d: np.ndarray
    band: float
    bounds: _Bounds | None = None


class IncrementalBarrier3D:
    """`fmm_static_barrier3d` of a growing known map, re-marched only near new nodes."""

    def __init__(self, grid: Grid3D, alpha_clip: float = 0.2, d_clip: float | None = None):
        self.grid = grid
        self.alpha_clip = alpha_clip
        self.d_clip = d_clip
        self._s: _State | None = None
        self._st: tuple | None = None
        self._h: tuple[float, np.ndarray] | None = None
        self.last_mode = "full"
        self.last_marched = 0

    def _full(self, occ: np.ndarray, sd: np.ndarray) -> Barrier3D:
        g = self.grid
        self.last_mode = "full"
        self.last_marched = g.size
        self._h = None
        phi = seed_phi3d(occ, sd, g)
        if not occ.any():
            self._s = None
            return fmm_static_barrier3d(phi, g, self.alpha_clip, self.d_clip)
        top, top_at, edt = math.inf, 0, None
        if self.d_clip is None:
            edt = distance_transform3d(occ, g).ravel()
            top_at = int(np.argmax(edt))
            top = float(edt[top_at])
        band = self.d_clip if self.d_clip is not None else self.alpha_clip * top
        barrier = fmm_static_barrier3d(phi, g, self.alpha_clip, band)
        self._s = _State(occ.copy(), sd, phi, top, top_at, barrier.h * barrier.d_clip,
                         barrier.d_clip, None if edt is None else _Bounds.exact(edt))
        self._h = (barrier.d_clip, barrier.h)
        return Barrier3D(g, barrier.h.copy(), barrier.d_clip)

    def update(self, occ: np.ndarray, sd: np.ndarray) -> Barrier3D:
        s, g = self._s, self.grid
        if s is None or s.sd is not sd or s.occ.shape != occ.shape:
            return self._full(occ, sd)
        from planner.fields import _distance_kernel3d as k3
        from planner.fields._distance_kernel import clip_h, new_nodes

        flat = new_nodes(s.occ.ravel(), np.ascontiguousarray(occ).ravel())
        if flat is None:  # a node became free
            return self._full(occ, sd)
        band = self._band_now(s)
        if not flat.size:
            return Barrier3D(g, self._h_of(s, band, clip_h), band)
        nz, ny, nx = g.shape
        iz, rem = np.divmod(flat, ny * nx)
        iy, ix = np.divmod(rem, nx)
        s.phi.flat[flat] = seed_phi3d(occ.flat[flat], sd.flat[flat], g)
        if self.d_clip is None:
            from planner.fields import _max_kernel3d

            s.bounds.add(iz, iy, ix)
            near = _max_kernel3d.nearest(s.top_at, ny, nx, g.dz, g.res, flat)
            if near < s.top:
                s.top, s.top_at = self._lower_max(s, near, occ)
            band = self._band_now(s)
        if band > s.band:
            return self._full(occ, sd)
        last = self._h
        same = last is not None and last[0] == band
        h = last[1].copy() if same else np.empty(0)
        st, pos = self._work(occ.size)
        box = self._region(iz, iy, ix, band)
        low = k3.block_bounds(flat, nz, ny, nx, g.dz, g.res, np.array(box, np.int64))
        marched = k3.remarch(s.d.ravel(), s.phi.ravel(), st, pos, nz, ny, nx,
                             np.array(g.spacing), band, flat, SLACK_CELLS, h.ravel(), low,
                             np.array(box, np.int64))
        if marched < 0:
            return self._full(occ, sd)
        self.last_mode, self.last_marched = "window", marched
        if same:
            self._h = (band, h)
        else:
            h = self._h_of(s, band, clip_h)
        return Barrier3D(g, h, band)

    def _region(self, iz, iy, ix, band: float) -> tuple[int, ...]:
        """The blocks (bz0, bz1, by0, by1, bx0, bx1) holding every node within the band
        plus the slack of a new node."""
        from planner.fields._distance_kernel3d import BLOCK

        g = self.grid
        reach = band + (SLACK_CELLS + MARGIN_CELLS) * max(g.res, g.dz)
        out = []
        for idx, sp, n in ((iz, g.dz, g.shape[0]), (iy, g.res, g.shape[1]),
                           (ix, g.res, g.shape[2])):
            c = int(math.ceil(reach / sp))
            out += [max(int(idx.min()) - c, 0) // BLOCK, min(int(idx.max()) + c, n - 1) // BLOCK]
        return tuple(out)

    def _h_of(self, s: _State, band: float, clip_h) -> np.ndarray:
        last = self._h
        if last is not None and last[0] == band:
            h = last[1].copy()
        else:
            h = clip_h(s.d.ravel(), band).reshape(s.d.shape)
        self._h = (band, h)
        return h

    def _work(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self._st is None or self._st[0].size != n:
            self._st = (np.zeros(n, np.int8), np.zeros(n, np.int64))
        return self._st

    def _band_now(self, s: _State) -> float:
        return self.d_clip if self.d_clip is not None else self.alpha_clip * s.top

    def _lower_max(self, s: _State, at_top: float, occ: np.ndarray) -> tuple[float, int]:
        """incremental._lower_max in 3D."""
        from planner.fields import _max_kernel, _max_kernel3d

        g, b = self.grid, s.bounds
        lower = min(s.top, at_top)
        if b.lag_n <= PENDING_MAX:
            if b.heap is None:
                b.heap = (np.empty(b.ub.size), np.empty(b.ub.size, np.int64),
                          np.empty(b.ub.size, np.int64))
                _max_kernel.build(b.ub, *b.heap)
            top, at = _max_kernel3d.lower_max(b.ub, b.seen, *b.heap, b.lag[0], b.lag[1],
                                              b.lag[2], b.lag_n, g.shape[1], g.shape[2],
                                              g.dz, g.res, lower, CHECK_BUDGET)
            if top >= 0:
                return (top, at) if at >= 0 else (lower, s.top_at)
        s.bounds = _Bounds.exact(distance_transform3d(occ, g).ravel())
        at = int(np.argmax(s.bounds.ub))
        return float(s.bounds.ub[at]), at


class PartialArrival3D(Arrival3D):
    """A lazy re-march's T_C: final on the read set; `complete()` is the whole map."""

    def __init__(self, grid: Grid3D, T: np.ndarray, unreachable_value: float,
                 source: IncrementalArrival3D, generation: int):
        super().__init__(grid, T, unreachable_value)
        self._source = source
        self._generation = generation

    def complete(self) -> Arrival3D:
        return self._source.completed(self._generation)


class IncrementalArrival3D:
    """`arrival_time3d` of a growing known map (incremental_tc.IncrementalArrival's
    contract in 3D: a full march on the first call, when a node is removed, when a new
    node lies in the goal's seed (the ball and its frozen band, not the 2D class's three
    cells more: a full march of a 3D grid costs a hundred re-marches), or when the
    kernel's heap runs full)."""

    def __init__(self, grid: Grid3D, goal: tuple[float, float, float],
                 phi_goal: np.ndarray | None = None, order: int = 2, lazy: bool = False):
        self.grid = grid
        self.goal = goal
        self.phi_goal = goal_phi3d(grid, goal) if phi_goal is None else phi_goal
        self.order = order
        self.lazy = lazy
        # the seed's own nodes: inside the ball and its frozen band outside (a new node
        # there changes the seed: a full march); a new node beyond is re-marched like any
        # other, the seed nodes' times being below every node around them (never checked)
        self._near_goal = (self.phi_goal < max(grid.res, grid.dz)).ravel()
        self._phi_flat = np.ascontiguousarray(self.phi_goal, float).ravel()
        self._blocked: np.ndarray | None = None
        self._T: np.ndarray | None = None
        self._work = None
        self._top: float | None = None
        self._last: Arrival3D | None = None
        self._generation = 0
        self._completed: tuple[int, Arrival3D] | None = None
        self._ball: tuple | None = None  # the finish's offsets (fmm_finish3d.ball)
        self.last_mode = "full"
        self.last_marched = 0
        self.resumed = 0

    def update(self, blocked: np.ndarray, at: tuple[float, float, float, float] | None = None
               ) -> Arrival3D:
        """T_C after the scan that made `blocked`; lazy: `at` = (x, y, z, reach)."""
        if self.lazy and at is None:
            raise ValueError("IncrementalArrival3D(lazy=True).update needs at=(x, y, z, reach)")
        b0 = self._blocked
        if b0 is None or b0.shape != blocked.shape:
            return self._full(blocked)
        from planner.fields import _fmm_finish3d as fin
        from planner.fields import _fmm_kernel3d as k3

        g, w = self.grid, self._work
        count = fin.newly_blocked(b0.ravel(), np.ascontiguousarray(blocked).ravel(),
                                  self._near_goal, w.todo)
        if count < 0:
            return self._full(blocked)
        if not count:
            return self.ensure(*at) if self.lazy else self._last
        new = w.todo[:count].copy()
        fin.mark_near(new, *g.shape, EXTEND_CELLS_3D, w.near)
        self.last_marched, nc = k3.remarch(self._T, new, g.shape, g.spacing,
                                           self.order == 2, w,
                                           box=self._box(*at) if self.lazy else None)
        if self.last_marched < 0:
            return self._full(blocked)
        self.last_mode = "window"
        self._generation += 1
        return self._finish_changed(w.touched[:nc])

    def ensure(self, x: float, y: float, z: float, reach: float) -> Arrival3D:
        """The map with T final on the read set around (x, y, z) (lazy)."""
        w = self._work
        if not self.lazy or self._last is None or w is None or not w.nu:
            return self._last
        from planner.fields import _fmm_kernel3d as k3

        g = self.grid
        box = self._box(x, y, z, reach)
        if k3.box_state(self._T, w.st, g.shape[1], g.shape[2], box)[0] == 0:
            return self._last
        _, nc = k3.remarch(self._T, np.empty(0, np.int64), g.shape, g.spacing,
                           self.order == 2, w, box=box)
        self.resumed += 1
        return self._finish_changed(w.touched[:nc])

    def completed(self, generation: int | None = None) -> Arrival3D:
        """The whole map final: the paused march finished on a copy (cached per update)."""
        if generation is not None and generation != self._generation:
            raise ValueError("PartialArrival3D.complete: the field is from an earlier scan")
        if self._completed is not None and self._completed[0] == self._generation:
            return self._completed[1]
        from planner.fields import _fmm_kernel3d as k3

        g = self.grid
        T, c = self._T.copy(), self._work.copy()
        nz, ny, nx = g.shape
        k3.remarch(T, np.empty(0, np.int64), g.shape, g.spacing, self.order == 2, c,
                   box=np.array([0, nz - 1, 0, ny - 1, 0, nx - 1]))
        full = finish3d(T.reshape(g.shape), self._blocked, g, self.phi_goal)
        self._completed = (self._generation, full)
        return full

    def _box(self, x: float, y: float, z: float, reach: float) -> np.ndarray:
        return read_box(self.grid, x, y, z, reach, READ_MARGIN_3D)

    def _full(self, blocked: np.ndarray) -> Arrival3D:
        from planner.fields import _fmm_finish3d as fin
        from planner.fields._fmm_kernel3d import Work

        g = self.grid
        raw = march_arrival3d(blocked, g, self.phi_goal, self.order)
        self._T = np.ascontiguousarray(raw).ravel()
        self.last_mode, self.last_marched = "full", raw.size
        self._blocked = np.ascontiguousarray(blocked).copy()
        self._top = None
        self._generation += 1
        if self._work is None:
            self._work = Work(raw.size)
        self._work.clear_paused()
        self._work.near[:] = 0
        fin.mark_near(np.flatnonzero(blocked), *g.shape, EXTEND_CELLS_3D, self._work.near)
        if self.lazy:
            full = finish3d(raw, blocked, g, self.phi_goal, unreachable_bound(g))
            self._last = PartialArrival3D(g, full.T, full.unreachable_value, self,
                                          self._generation)
        else:
            self._last = finish3d(raw, blocked, g, self.phi_goal)
            self._top = None
        return self._last

    def _finish_changed(self, changed: np.ndarray) -> Arrival3D:
        """The last map with the finish rewritten at the changed nodes (a copy)."""
        from planner.fields import _fmm_finish3d as fin

        g, w = self.grid, self._work
        if self.lazy:
            unreachable = unreachable_bound(g)
        else:
            top = (fin.finite_max(self._T) if self._top is None
                   else fin.changed_max(self._T, changed, w.told, self._top))
            self._top = top
            unreachable = top + seed_radius(g) + margin(g)
        out = self._last.T.copy()
        if self._ball is None:
            self._ball = fin.ball(g.shape[1], g.shape[2], EXTEND_CELLS_3D, g.dz, g.res)
        fin.finish_changed(self._T, self._blocked.ravel(), self._phi_flat, changed,
                           *g.shape, g.dz, g.res, seed_radius(g), EXTEND_CELLS_3D, out.ravel(),
                           self._last.unreachable_value, unreachable, w.near, w.mark,
                           w.todo, *self._ball)
        if self.lazy:
            self._last = PartialArrival3D(g, out, unreachable, self, self._generation)
        else:
            self._last = Arrival3D(g, out, float(unreachable))
        return self._last
