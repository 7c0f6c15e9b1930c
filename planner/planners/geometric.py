"""What the geometric planners (A*, FMM descent, Q-learning) share: a path on the known
grid, followed kinematically at `u_max` (the paper's comparison, method page section 5).

A geometric planner answers every step with a `Decision` whose `path` is the rest of its
current path from the vehicle's pose; the simulator moves the vehicle along it at
`u_max` (no dynamics), so the run's metrics are those of the path itself: its length,
its exact clearance, and length / u_max for time. In `local` sensing the planner
replans when the sonar's newly revealed cells block the rest of its path: the known
map only grows, so a path that is still free stays as short as any other.

Occupancy rules on the node grid (`occ[iy, ix]` True inside an obstacle):
- a move between 8-neighbours needs both nodes free and, for a diagonal, both
  orthogonal neighbours free (no corner cutting, as in the MovingAI benchmarks);
- a line-of-sight shortcut (smoothing) needs all four nodes of every cell it crosses
  free, which implies the nearest node of every point on it is free;
- a path is blocked when the nearest node of any point on it is known blocked.
"""

from __future__ import annotations

import math
import time
from typing import Annotated, Any

import numpy as np

from planner.planners.base import Decision, Observation, WorldSpec, param, typed_params
from planner.sensing.sonar import KnownMap
from planner.world.grid import Grid

SQRT2 = math.sqrt(2.0)
# 8-neighbourhood as (diy, dix, step length in cells)
MOVES = ((0, 1, 1.0), (1, 0, 1.0), (0, -1, 1.0), (-1, 0, 1.0),
         (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))
PREDICTED_POINTS = 21  # path vertices reported as the decision's "predicted" poses


@typed_params
class PathParams:
    """Parameters shared by the geometric planners."""

    u_max: Annotated[float, param(
        "Speed at which the vehicle follows the path.", "m/s", gt=0.0, le=50.0)] = 2.0
    dt: Annotated[float, param(
        "Planner step (how often the path is checked against the known map).",
        "s", gt=0.0, le=2.0)] = 0.1
    smooth: Annotated[bool, param(
        "Shorten the grid path by line-of-sight shortcuts on the known map.")] = True


# -- grid helpers ------------------------------------------------------------------------
def nearest_free(occ: np.ndarray, grid: Grid, x: float, y: float, radius: int = 4
                 ) -> tuple[int, int] | None:
    """The free node nearest to (x, y) within `radius` cells, or None."""
    iy, ix = grid.index(x, y)
    if not occ[iy, ix]:
        return iy, ix
    ny, nx = occ.shape
    best, best_d = None, math.inf
    for jy in range(max(0, iy - radius), min(ny, iy + radius + 1)):
        for jx in range(max(0, ix - radius), min(nx, ix + radius + 1)):
            if not occ[jy, jx]:
                d = math.hypot(grid.x0 + jx * grid.res - x, grid.y0 + jy * grid.res - y)
                if d < best_d:
                    best, best_d = (jy, jx), d
    return best


def nodes_to_xy(nodes: list[tuple[int, int]], grid: Grid) -> np.ndarray:
    a = np.asarray(nodes, float).reshape(-1, 2)
    return np.column_stack([grid.x0 + a[:, 1] * grid.res, grid.y0 + a[:, 0] * grid.res])


def path_length(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def _samples(a: np.ndarray, b: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    n = max(2, int(math.ceil(math.hypot(*(b - a)) / (0.25 * res))) + 1)
    s = np.linspace(0.0, 1.0, n)
    return a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])


def line_of_sight(occ: np.ndarray, grid: Grid, a: np.ndarray, b: np.ndarray) -> bool:
    """True if every cell the segment a-b crosses has four free corner nodes."""
    x, y = _samples(a, b, grid.res)
    fx = np.clip((x - grid.x0) / grid.res, 0, occ.shape[1] - 1)
    fy = np.clip((y - grid.y0) / grid.res, 0, occ.shape[0] - 1)
    ix0, iy0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
    ix1 = np.minimum(ix0 + 1, occ.shape[1] - 1)
    iy1 = np.minimum(iy0 + 1, occ.shape[0] - 1)
    return not (occ[iy0, ix0] | occ[iy0, ix1] | occ[iy1, ix0] | occ[iy1, ix1]).any()


def path_blocked(occ: np.ndarray, grid: Grid, xy: np.ndarray) -> bool:
    """True if the nearest node of any point of the polyline is blocked."""
    for a, b in zip(xy[:-1], xy[1:], strict=True):
        x, y = _samples(a, b, grid.res)
        ix = np.clip(np.rint((x - grid.x0) / grid.res).astype(int), 0, occ.shape[1] - 1)
        iy = np.clip(np.rint((y - grid.y0) / grid.res).astype(int), 0, occ.shape[0] - 1)
        if occ[iy, ix].any():
            return True
    return False


def shortcut(occ: np.ndarray, grid: Grid, xy: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight smoothing: from each kept vertex, jump to the farthest
    vertex still in sight (the first and last vertices are kept)."""
    if len(xy) <= 2:
        return xy
    out = [xy[0]]
    i = 0
    while i < len(xy) - 1:
        j = i + 1
        while j + 1 < len(xy) and line_of_sight(occ, grid, xy[i], xy[j + 1]):
            j += 1
        out.append(xy[j])
        i = j
    return np.asarray(out)


# -- the planner -------------------------------------------------------------------------
class GeometricPlanner:
    """A path planner on the known map; subclasses implement `plan`."""

    name = "geometric"
    Params = PathParams

    def __init__(self, params: Any, world: WorldSpec):
        self.params = params
        self.world = world
        self.grid = world.grid
        self.path: np.ndarray | None = None  # (m, 2) current path, world coordinates
        self.raw_length: float | None = None  # the search's own length before smoothing
        self._s = 0.0  # arc length along the path reached so far, m
        self._cum = np.zeros(1)
        self._version: int | None = None
        self.plans = 0
        self.plan_ms: list[float] = []

    def plan(self, known: KnownMap, x: float, y: float) -> np.ndarray | None:
        """A path (m, 2) from (x, y) to the goal on the known map, or None."""
        raise NotImplementedError

    def stats(self) -> dict[str, Any]:
        """Planning cost and the search's own path length (for the comparison tables)."""
        return {"plans": self.plans, "plan_ms_total": round(sum(self.plan_ms), 2),
                "raw_length": None if self.raw_length is None else round(self.raw_length, 4)}

    def _replan(self, obs: Observation) -> bool:
        t0 = time.perf_counter()
        path = self.plan(obs.known, obs.x, obs.y)
        if path is not None:
            if np.hypot(*(path[0] - (obs.x, obs.y))) > 1e-9:
                path = np.vstack([[obs.x, obs.y], path])
            if self.params.smooth:
                path = shortcut(obs.known.occ, self.grid, path)
            path = path[np.r_[True, np.hypot(*np.diff(path, axis=0).T) > 1e-12]]
        self.path, self._s = path, 0.0
        if path is not None:
            self._cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        self.plan_ms.append((time.perf_counter() - t0) * 1e3)
        self.plans += 1
        return True

    def _remaining(self, x: float, y: float) -> np.ndarray:
        """The rest of the path from (x, y). The vehicle moves along the path, at most
        u_max * dt a step: the nearest point within that reach ahead of the last known
        arc position is where it is (ties to the farthest, so a path that passes the
        same point twice is not replayed)."""
        p, cum = self.path, self._cum
        if len(p) < 2:
            return np.vstack([[x, y], p[-1:]])
        reach = self._s + 2.0 * self.params.u_max * self.params.dt + 1e-6
        lo = max(int(np.searchsorted(cum, self._s, side="right")) - 1, 0)
        hi = min(int(np.searchsorted(cum, reach, side="right")), len(p) - 1)
        a, b = p[lo:hi], p[lo + 1:hi + 1]
        ab = b - a
        L2 = np.maximum((ab**2).sum(axis=1), 1e-18)
        t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / L2, 0.0, 1.0)
        d = np.hypot(a[:, 0] + t * ab[:, 0] - x, a[:, 1] + t * ab[:, 1] - y)
        arc = cum[lo:hi] + t * np.sqrt(L2)
        ok = (d <= d.min() + 1e-9) & (arc <= reach)
        k = int(np.flatnonzero(ok)[-1]) if ok.any() else int(np.argmin(d))
        self._s = float(arc[k])
        return np.vstack([[x, y], p[lo + k + 1:]])

    def step(self, obs: Observation) -> Decision:
        t0 = time.perf_counter()
        updated = False
        if obs.known.version != self._version:
            rest = None if self.path is None else self._remaining(obs.x, obs.y)
            if rest is None or path_blocked(obs.known.occ, self.grid, rest):
                updated = self._replan(obs)
            self._version = obs.known.version
        field_ms = (time.perf_counter() - t0) * 1e3
        if self.path is None:
            here = np.array([[obs.x, obs.y, obs.psi]])
            return Decision(u=0.0, r=0.0, predicted=here, solver=self.name,
                            solver_status="no-path", fallback="no-path", field_updated=updated,
                            field_ms=field_ms, path=here[:, :2])
        rest = self._remaining(obs.x, obs.y)
        psi = np.arctan2(np.diff(rest[:, 1]), np.diff(rest[:, 0]))
        psi = np.concatenate([psi, psi[-1:]]) if len(psi) else np.array([obs.psi])
        ahead = np.column_stack([rest, psi])[:PREDICTED_POINTS]  # the view's horizon
        return Decision(
            u=self.params.u_max, r=0.0, predicted=ahead,
            solver=self.name, solver_status="ok", field_updated=updated, field_ms=field_ms,
            path=rest, extra={"replans": self.plans},
        )
