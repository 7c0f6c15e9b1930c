"""The FMM barrier h updated after a sonar scan instead of recomputed (method page,
section 2; issue 11). The arrival time T_C's counterpart is `incremental_tc.py`.

A scan only adds blocked nodes, and the march's value at a node depends only on the
nodes between it and its nearest zero contour, which moved only next to the new nodes:
d can change only at nodes no farther from a new node than their old |d| (capped at the
band d_clip). `fields/_distance_kernel.remarch` (numba) re-marches exactly those nodes
(plus `SLACK_CELLS`) with scikit-fmm's own arithmetic and order, the nodes around them
taking part with their stored values, so the result is scikit-fmm's full march (bit
for bit from scratch; over a scan sequence within 1e-4 of d_clip, tests/core/
test_incremental.py). The work follows the nodes whose d really changes, not a window.
The paper's relative band d_clip = alpha_clip max(d) changes with max(d), which new
nodes can only lower: while they stay at least max(d) from a node where it is attained,
that node keeps it and max(d) is unchanged; otherwise the new maximum is found exactly
by `fields/_max_kernel.lower_max` (numba): per node a bound, the distance to one
blocked node, checked against the nodes blocked since the last distance transform only
at the nodes a max-heap on the bound brings up above that node's new value (the module
says why that is exact); a fresh transform only when the lag or the checks grow large.
h = clip(d / d_clip) is recomputed by the kernel at the nodes it re-marched (the only
ones whose d can change) while d_clip stays, else everywhere in one pass, into a new
array each time (the old BarrierField's h stays as it was: frame snapshots and solver
inputs hold it; the copy of a 1,001 x 1,001 h costs about 0.7 ms).
Anything else (a node removed, a new raster, the first obstacles, the band growing) is
a full recompute with `fmm_static_barrier`'s arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner import kernels
from planner.fields.barrier import BarrierField, fmm_static_barrier
from planner.world.grid import Grid, seed_phi

MARGIN_CELLS = 3  # extra cells around every window (the march's one-sided border stencil)
SLACK_CELLS = 6  # cells: how much farther than its old |d| a re-marched node may be


@dataclass
class _Bounds:
    """max(d)'s bounds (fields/_max_kernel.py): per node the distance `ub` (m) to one
    blocked node, how many nodes of the lag it accounts for (`seen`), the max-heap on ub
    (built on first use), and the lag: the nodes blocked since the distance transform."""

    ub: np.ndarray
    seen: np.ndarray
    heap: tuple | None = None
    lag_y: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    lag_x: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    lag_n: int = 0

    @classmethod
    def exact(cls, edt: np.ndarray) -> _Bounds:
        return cls(edt, np.zeros(edt.size, np.int64))

    def add(self, rows: np.ndarray, cols: np.ndarray) -> None:
        end = self.lag_n + rows.size
        if end > self.lag_y.size:
            cap = max(2 * self.lag_y.size, end, 1024)
            self.lag_y = np.resize(self.lag_y, cap)
            self.lag_x = np.resize(self.lag_x, cap)
        self.lag_y[self.lag_n:end] = rows
        self.lag_x[self.lag_n:end] = cols
        self.lag_n = end


@dataclass
class _State:
    occ: np.ndarray  # the known obstacle nodes the fields were built on
    sd: np.ndarray  # the raster's exact edge distances (identity: a new raster -> full)
    phi: np.ndarray
    top: float  # max(d): the largest distance (m) from a node to the nearest blocked node
    top_at: int  # a node where it is attained (flat index)
    d: np.ndarray  # signed distance (m), exact up to `band`, +-band beyond
    band: float
    bounds: _Bounds | None = None  # max(d)'s per-node bounds (the paper's relative band)


class IncrementalBarrier:
    """`fmm_static_barrier` of a growing known map, re-marched only near new nodes.

    `update(occ, sd)` returns the BarrierField for the known nodes `occ`; the result
    equals the full recompute within the march's truncation (tests/core/
    test_incremental.py: within 1 % of d_clip over every scan of the bundled scenarios).
    """

    def __init__(self, grid: Grid, alpha_clip: float = 0.2, d_clip: float | None = None):
        self.grid = grid
        self.alpha_clip = alpha_clip
        self.d_clip = d_clip
        self._s: _State | None = None
        self.last_mode = "full"  # "full" or "window": what the last update did
        self._st: tuple | None = None  # the re-march's node states (kept clean), heap slots
        self._h: tuple[float, np.ndarray] | None = None  # the last h and its band

    def _full(self, occ: np.ndarray, sd: np.ndarray) -> BarrierField:
        g = self.grid
        self.last_mode = "full"
        self._h = None
        phi = seed_phi(occ, sd, g.res)
        if not occ.any():
            self._s = None
            return fmm_static_barrier(phi, g, self.alpha_clip, self.d_clip)
        top, top_at = math.inf, 0  # max(d) is not needed for a band in metres
        edt = None
        if self.d_clip is None:  # as fmm_static_barrier computes it
            edt = _distance_transform(occ, g.res)
            top, top_at = _argmax(edt)
        d_clip = self.d_clip if self.d_clip is not None else self.alpha_clip * top
        barrier = fmm_static_barrier(phi, g, self.alpha_clip, d_clip)
        self._s = _State(occ.copy(), sd, phi, top, top_at, barrier.h * barrier.d_clip,
                         barrier.d_clip, None if edt is None else _Bounds.exact(edt))
        return barrier

    def update(self, occ: np.ndarray, sd: np.ndarray) -> BarrierField:
        s = self._s
        g = self.grid
        if s is None or s.sd is not sd or s.occ.shape != occ.shape:
            return self._full(occ, sd)
        dk = kernels.module("planner.fields._distance_kernel")  # compiled, or its Python
        new_nodes, remarch = dk.new_nodes, dk.remarch

        flat = new_nodes(s.occ.ravel(), np.ascontiguousarray(occ).ravel())
        if flat is None:  # a node became free
            return self._full(occ, sd)
        if not flat.size:
            return BarrierField(g, self._h_of(s, self._band_now(s)), self._band_now(s))
        rows, cols = np.divmod(flat, occ.shape[1])
        res = g.res
        # phi is pointwise in (occ, sd): only the new nodes change
        s.phi.flat[flat] = seed_phi(occ.flat[flat], sd.flat[flat], res)
        if self.d_clip is None:  # max(d) only lowers, and only if a new node is nearer
            _max_kernel = kernels.module("planner.fields._max_kernel")

            s.bounds.add(rows, cols)  # every new node, for later checks
            nearest = _max_kernel.nearest(s.top_at, occ.shape[1], res, flat)
            if nearest < s.top:
                s.top, s.top_at = _lower_max(s, nearest, occ, res)
        d_clip = self._band_now(s)
        if d_clip > s.band:  # the band grew (only possible with a fixed d_clip change)
            return self._full(occ, sd)
        last = self._h
        same = last is not None and last[0] == d_clip
        # the same band: h changes only where d does, at the re-marched nodes (the
        # kernel writes them); else h everywhere, from d, after the march
        h = last[1].copy() if same else np.empty((0, 0))
        st, pos = self._work(occ.size)
        if remarch(s.d.ravel(), s.phi.ravel(), st, pos, *occ.shape, res, d_clip, flat,
                   SLACK_CELLS, h.ravel()) < 0:  # cannot happen (the heap holds all)
            return self._full(occ, sd)
        if same:
            self._h = (d_clip, h)
        else:
            h = self._h_of(s, d_clip)  # everywhere, from the re-marched d
        self.last_mode = "window"
        return BarrierField(g, h, d_clip)

    def _h_of(self, s: _State, d_clip: float) -> np.ndarray:
        """h = clip(d / d_clip): the last h when the band is its band (d unchanged since),
        else from d everywhere; a new array every time (callers keep old ones)."""
        last = self._h
        if last is not None and last[0] == d_clip:
            h = last[1].copy()
        else:
            clip_h = kernels.module("planner.fields._distance_kernel").clip_h
            h = clip_h(s.d.ravel(), d_clip).reshape(s.d.shape)
        self._h = (d_clip, h)
        return h

    def _work(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self._st is None or self._st[0].size != n:
            self._st = (np.zeros(n, np.int8), np.zeros(n, np.int64))
        return self._st

    def _band_now(self, s: _State) -> float:
        if self.d_clip is not None:
            return self.d_clip
        return self.alpha_clip * s.top


PENDING_MAX = 50_000  # nodes blocked since the transform before a fresh one pays
CHECK_BUDGET = 20_000_000  # lag nodes one call may scan before a fresh transform pays


def _distance_transform(occ: np.ndarray, res: float) -> np.ndarray:
    """The exact distance transform (m) of `max_distance`, flat."""
    from scipy import ndimage  # imported on first use: startup time

    return ndimage.distance_transform_edt(~occ, sampling=res).ravel()


def _argmax(edt: np.ndarray) -> tuple[float, int]:
    k = int(np.argmax(edt))
    return float(edt[k]), k


def _lower_max(s: _State, at_top: float, occ: np.ndarray, res: float
               ) -> tuple[float, int]:
    """The exact max(d) after the lag's nodes became blocked, without a distance
    transform of the map: the old maximiser's new value `at_top` is a lower bound, and
    `fields/_max_kernel.lower_max` checks the nodes whose bound exceeds it from the
    largest bound down, until one's bound is exact; a fresh transform when the lag or
    the checks grow large."""
    _max_kernel = kernels.module("planner.fields._max_kernel")  # compiled, or its Python
    b = s.bounds
    lower = min(s.top, at_top)
    if b.lag_n <= PENDING_MAX:
        if b.heap is None:
            b.heap = (np.empty(b.ub.size), np.empty(b.ub.size, np.int64),
                      np.empty(b.ub.size, np.int64))
            _max_kernel.build(b.ub, *b.heap)
        top, at = _max_kernel.lower_max(b.ub, b.seen, *b.heap, b.lag_y, b.lag_x, b.lag_n,
                                        occ.shape[1], res, lower, CHECK_BUDGET)
        if top >= 0:
            return (top, at) if at >= 0 else (lower, s.top_at)
    s.bounds = _Bounds.exact(_distance_transform(occ, res))
    return _argmax(s.bounds.ub)
