"""MPC-APFCBF: the same MPC as MPC-FMCBF with `h` from an artificial potential field's
repulsion (paper section 6, ref. [27]; method page section 5).

The repulsive potential of Khatib's field, with influence only within `rho0` metres of
an obstacle,

    U(rho) = 1/2 eta (1/rho - 1/rho0)^2   for 0 < rho < rho0,   0 beyond,

is turned into a barrier of the same shape as the FMM one (0 on the boundary, 1 far
away, negative inside). With U measured in units of 1/2 eta / rho0^2 (the scale drops
out, so there is no eta to choose), U = (rho0 / rho - 1)^2 and

    h(rho) = 1 / (1 + U) = 1 / (1 + (rho0 / rho - 1)^2)   in water (rho > 0),
    h(rho) = rho / rho0                                   inside (rho <= 0),

which is 0 at the boundary, 1/2 at rho0 / 2 and exactly 1 (flat) beyond rho0: the
short-range influence is the defining difference from the FMM barrier, whose band
reaches `d_clip` (typically several metres). rho is the exact Euclidean distance to
the known obstacles, marched exactly as the FMM barrier's distance is (so the two
fields differ only in the profile and the band). Moving obstacles get the same
h of their own exact signed distance, translated with them (no velocity adjustment:
that is the FMM method's own idea).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner.fields.barrier import BarrierField, MovingTerm, distance_field
from planner.geometry import MovingObstacle
from planner.grid import Grid, seed_phi
from planner.planners.base import check_range, register
from planner.planners.mpc import MPCParams, MPCPlanner
from planner.sonar import KnownMap


@dataclass(frozen=True)
class APFParams(MPCParams):
    """MPC parameters plus the repulsion's range of influence."""

    rho0: float = 2.5
    """Range of influence of the repulsion, metres (h = 1 beyond it)."""
    profile: Literal["khatib", "linear"] = "khatib"
    """h from Khatib's repulsion (default), or linear min(rho / rho0, 1) (an ablation:
    the FMM barrier's shape with a short band)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("rho0", self.rho0, 0.0, 1e3, lo_open=True)


def apf_barrier(rho: np.ndarray, rho0: float, profile: str = "khatib") -> np.ndarray:
    """h(rho) of the repulsive potential: rho signed distance (m), negative inside."""
    rho = np.asarray(rho, float)
    if profile == "linear":
        return np.clip(rho / rho0, -1.0, 1.0)
    pos = np.maximum(rho, 1e-12)
    h_out = 1.0 / (1.0 + np.square(np.maximum(rho0 / pos - 1.0, 0.0)))
    return np.where(rho <= 0, np.clip(rho / rho0, -1.0, 0.0), h_out)


def signed_distance_grid(occ: np.ndarray, sd: np.ndarray, res: float, reach: float
                         ) -> np.ndarray:
    """Signed distance (m) to the boundary of `occ`, marched as the FMM barrier's own
    distance (zero contour on the true boundary), exact up to `reach`, +-reach beyond."""
    if not occ.any():
        return np.full(occ.shape, reach)
    return distance_field(seed_phi(occ, sd, res), res, narrow=reach)


@register
class APFCBFPlanner(MPCPlanner):
    """MPC with the APF repulsion as its barrier; everything else is MPC-FMCBF's."""

    name = "mpc-apfcbf"
    Params = APFParams

    def build_barrier(self, known: KnownMap) -> BarrierField:
        g = self.grid
        p = self.params
        rho = signed_distance_grid(known.occ, known.raster.sd, g.res, p.rho0 + 2 * g.res)
        return BarrierField(g, apf_barrier(rho, p.rho0, p.profile), p.rho0)

    def build_moving_terms(self, tracks: list, d_clip: float) -> list:
        return [exact_moving_term(m, self.grid.res, d_clip,
                                  lambda sd: apf_barrier(sd, self.params.rho0, self.params.profile),
                                  self._mover_cache) for m in tracks]


def exact_moving_term(obstacle: MovingObstacle, res: float, reach: float, shape,
                      cache: dict | None = None) -> MovingTerm:
    """A moving obstacle's barrier `shape(signed distance)` on a patch in its t = 0
    frame covering `reach` metres around it (1 beyond), translated with it."""
    key = ("exact", obstacle.index, reach)
    if cache is not None and key in cache:
        return cache[key]
    minx, miny, maxx, maxy = obstacle.shape0.bounds
    pad = reach + 3 * res
    x0 = np.floor((minx - pad) / res) * res
    y0 = np.floor((miny - pad) / res) * res
    nx = int(np.ceil((maxx + pad - x0) / res)) + 1
    ny = int(np.ceil((maxy + pad - y0) / res)) + 1
    grid = Grid((ny, nx), res, x0, y0)
    X, Y = grid.mesh()
    h0 = shape(obstacle.signed_distance(X, Y, np.zeros_like(X)))
    term = MovingTerm(obstacle.index, grid, np.asarray(h0, float), obstacle.velocity)
    if cache is not None:
        cache[key] = term
    return term
