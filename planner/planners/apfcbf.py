"""MPC-APFCBF: the same MPC as MPC-FMCBF with `h` from an artificial potential field's
repulsion (paper section 6, ref. [27]; method page section 5).

The repulsive potential of Khatib's field, with influence only within `rho0` metres of
an obstacle,

    U(rho) = 1/2 eta (1/rho - 1/rho0)^2   for 0 < rho < rho0,   0 beyond,

is turned into a barrier of the same shape as the FMM one (0 on the boundary, 1 far
away, negative inside). With U measured in units of 1/2 eta / rho0^2 (the scale drops
out into `apf_gain`, default 1), U = (rho0 / rho - 1)^2 and

    h(rho) = 1 / (1 + U) = 1 / (1 + (rho0 / rho - 1)^2)   in water (rho > 0),
    h(rho) = rho / rho0                                   inside (rho <= 0),

which is 0 at the boundary, 1/2 at rho0 / 2 and exactly 1 (flat) beyond rho0: the
short-range influence is the defining difference from the FMM barrier, whose band
reaches `d_clip` (typically several metres). The paper gives no formula (it cites [27])
and says only that the APF barrier affects "only the immediate grid" around an
obstacle, so the default `rho0` is one cell of the field grid. Open parameters:
`rho0` (metres), `apf_profile` (`khatib` as above, or `linear`: U = rho0/rho - 1, so
h = rho/rho0 at gain 1) and `apf_gain` (h = 1 / (1 + apf_gain U)).
rho is the exact Euclidean distance to the known obstacles, marched exactly as the FMM
barrier's distance is (so the two fields differ only in the profile and the band).
Moving obstacles get the same
h of their own exact signed distance, translated with them (no velocity adjustment:
that is the FMM method's own idea).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from planner.fields.barrier import BarrierField, MovingTerm, distance_field
from planner.planners.base import param, register, typed_params
from planner.planners.mpc import MPCParams, MPCPlanner
from planner.sensing.sonar import KnownMap
from planner.world.geometry import MovingObstacle
from planner.world.grid import Grid, seed_phi


@typed_params
class APFParams(MPCParams):
    """MPC parameters plus the repulsion's range of influence, profile and gain."""

    rho0: Annotated[float | None, param(
        "Range of influence of the repulsion (h = 1 beyond it); null: one cell of the field grid "
        "(the paper: the APF barrier affects \"only the immediate grid\").",
        "m", gt=0.0, le=1e3)] = None
    apf_profile: Annotated[Literal["khatib", "linear"], param(
        "Repulsive potential U: \"khatib\" (rho0/rho - 1)^2 (Khatib's, ref. [27]'s family), or "
        "\"linear\" rho0/rho - 1, for which h = rho/rho0 (linear in distance) at gain 1."
    )] = "khatib"
    apf_gain: Annotated[float, param(
        "Weight of the potential in h = 1 / (1 + apf_gain U) (1: h = 1/2 where U = 1).",
        gt=0.0, le=1e6)] = 1.0


def apf_barrier(rho: np.ndarray, rho0: float, profile: str = "khatib", gain: float = 1.0
                ) -> np.ndarray:
    """h(rho) = 1 / (1 + gain U(rho)) of the repulsive potential U, 0 beyond rho0.

    rho is the signed distance (m), negative inside, where h = rho / rho0 (>= -1) so the
    zero level stays on the boundary. U = (rho0/rho - 1)^k, k = 2 ("khatib") or 1
    ("linear": h = rho / rho0 exactly at gain 1).
    """
    rho = np.asarray(rho, float)
    pos = np.maximum(rho, 1e-12)
    base = np.maximum(rho0 / pos - 1.0, 0.0)
    potential = np.square(base) if profile == "khatib" else base
    h_out = 1.0 / (1.0 + gain * potential)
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

    @property
    def rho0(self) -> float:
        """The range of influence in metres (None in the parameters: one cell)."""
        return self.params.rho0 if self.params.rho0 is not None else self.grid.res

    def _profile(self, rho: np.ndarray) -> np.ndarray:
        p = self.params
        return apf_barrier(rho, self.rho0, p.apf_profile, p.apf_gain)

    def build_barrier(self, known: KnownMap) -> BarrierField:
        g = self.grid
        rho = signed_distance_grid(known.occ, known.raster.sd, g.res, self.rho0 + 2 * g.res)
        return BarrierField(g, self._profile(rho), self.rho0)

    def build_moving_terms(self, tracks: list, d_clip: float) -> list:
        return [exact_moving_term(m, self.grid.res, d_clip, self._profile, self._mover_cache)
                for m in tracks]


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
