"""MPC-FMCBF in a 3D world (issue 22): paper eq. 5 with depth.

The decision is one velocity (u, r, w), held over the p-step prediction (c = 1), on
the kinematics x' = u cos psi + cx, y' = u sin psi + cy, z' = w + cz, psi' = r:

    J = Q sum_{i=1}^{p-1} t_c(x_i) + Qp t_c(x_p) + R r^2 + Rw w^2 [+ w_h (1 - cos(psi_p - psi_des))]
    0 <= u <= u_max, |r| <= r_max, |w| <= w_max (the vehicle's), increments per step:
    du in [du_min, du_max], |dr| <= dr_max, |dw| <= w_rate dt
    t_c(x_p) <= t_c(x_0)                                            (no reversing)
    h(x_{i+1}, t_{i+1}) - h(x_i, t_i) >= -gamma h(x_i, t_i)           (discrete CBF)

with t_c and h trilinear on the 3D fields (planner/fields/arrival3d.py, barrier3d.py:
the seabed, the surface and the prisms the sonar has seen are obstacles), the heading
cure on the horizontal part of -grad T_C, the movers translated ("translate") or held
("static"), the same fallbacks. The search is the sampled one over the (u, r, w) box
(compiled: planner/planners/_kernel3d.py; numpy: mpc3d_eval.py, the same choice to the
bit); CasADi plans in 2D only. The field state (`Fields3D`) is apart from the search.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from planner.fields.arrival3d import Arrival3D, arrival_time3d, goal_phi3d
from planner.fields.barrier3d import Barrier3D, fmm_static_barrier3d, moving_term3d
from planner.fields.incremental3d import IncrementalArrival3D, IncrementalBarrier3D
from planner.planners import mpc3d_eval as ev3
from planner.planners.base import Decision, Observation, ParamError, WorldSpec, register_depth
from planner.planners.mpc_params import MPCParams
from planner.vehicle.heave import Heave
from planner.world.grid3d import seed_phi3d

PARALLEL_FIELDS = True
"""The incremental h and T_C of a scan updated at once, h on a second thread (their
kernels release the GIL; the fields do not share state, so the result is the same);
False: one after the other (bench/bench_depth.py measures both)."""
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(1, thread_name_prefix="barrier3d")
    return _POOL


class Fields3D:
    """T_C and h of the known 3D map and the tracked movers, rebuilt when the known
    map's version or the tracked set changes (incrementally with `incremental_fields`,
    T_C lazily with `arrival_lazy`, the two at once: PARALLEL_FIELDS)."""

    def __init__(self, world: WorldSpec, params: MPCParams):
        self.grid = world.grid
        self.goal = tuple(world.goal)
        self.params = params
        self.phi_goal = goal_phi3d(self.grid, self.goal)
        self.version: int | None = None
        self.tracks: tuple = ()
        self.tracks_d_clip: float | None = None
        self.mover_cache: dict = {}
        self.arrival: Arrival3D | None = None
        self.barrier: Barrier3D | None = None
        self.incremental: IncrementalBarrier3D | None = None
        self.incremental_tc: IncrementalArrival3D | None = None
        self.changes = 0
        self.d_clips: list[float] = []

    def reach(self, obs: Observation, heave: Heave) -> tuple[float, float, float, float]:
        """(x, y, z, the farthest a rollout goes this step along any axis): where the
        step reads T_C."""
        p = self.params
        cx, cy = obs.current if p.current_aware else (0.0, 0.0)
        cz = obs.current_z if p.current_aware else 0.0
        horizontal = p.u_max + math.hypot(cx, cy)
        vertical = heave.w_max + abs(cz)
        return obs.x, obs.y, obs.z, max(horizontal, vertical) * p.horizon * p.dt

    def update(self, obs: Observation, heave: Heave, resume: bool = True) -> bool:
        p, g = self.params, self.grid
        changed = False
        known = obs.known
        if known.version != self.version or self.arrival is None:
            if p.incremental_fields:
                if self.incremental_tc is None:
                    self.incremental_tc = IncrementalArrival3D(
                        g, self.goal, self.phi_goal, p.fmm_order, lazy=p.lazy_arrival())
                    self.incremental = IncrementalBarrier3D(g, p.alpha_clip, p.d_clip)
                lazy = self.incremental_tc.lazy
                h = (_pool().submit(self.incremental.update, known.occ, known.raster.sd)
                     if PARALLEL_FIELDS else None)
                self.arrival = self.incremental_tc.update(
                    known.occ, self.reach(obs, heave) if lazy else None)
                barrier = (h.result() if h is not None
                           else self.incremental.update(known.occ, known.raster.sd))
            else:
                self.arrival = arrival_time3d(known.occ, g, self.goal, self.phi_goal,
                                              p.fmm_order)
                barrier = fmm_static_barrier3d(seed_phi3d(known.occ, known.raster.sd, g), g,
                                               p.alpha_clip, p.d_clip)
            barrier.movers = self.barrier.movers if self.barrier is not None else []
            self.barrier = barrier
            self.d_clips.append(float(barrier.d_clip))
            self.version = known.version
            changed = True
        if resume and self.incremental_tc is not None and self.incremental_tc.lazy:
            self.arrival = self.incremental_tc.ensure(*self.reach(obs, heave))
        ids = tuple(m.index for m in obs.tracks)
        if ids != self.tracks or self.barrier.d_clip != self.tracks_d_clip:
            self.barrier.movers = [moving_term3d(m, g, self.barrier.d_clip, p.k_v,
                                                 self.mover_cache) for m in obs.tracks]
            self.tracks = ids
            self.tracks_d_clip = self.barrier.d_clip
            changed = True
        if changed:
            self.changes += 1
        return changed


@register_depth
class MPC3DPlanner:
    """MPC-FMCBF with depth: the same name and parameters as the 2D planner (the 3D
    ones: `w_samples`, `Rw`), the vehicle's heave limits from the world."""

    name = "mpc-fmcbf"
    Params = MPCParams

    def __init__(self, params: MPCParams, world: WorldSpec):
        self.check_params(params)
        self.params = params
        self.world = world
        self.grid = world.grid
        self.heave = world.heave if world.heave is not None else Heave()
        self.fields = Fields3D(world, params)
        self._packed: tuple | None = None
        self._steps = np.arange(params.horizon + 1)

    @staticmethod
    def check_params(params: MPCParams) -> None:
        """What the 3D search cannot do: CasADi (ParamError naming the field)."""
        if params.solver != "sampled":
            raise ParamError("planner.params.solver: a 3D world (map.depth) plans with the "
                             "sampled search; 'casadi' plans in 2D only")

    @property
    def arrival(self) -> Arrival3D | None:
        return self.fields.arrival

    @property
    def barrier(self) -> Barrier3D | None:
        return self.fields.barrier

    @property
    def fields_version(self) -> int:
        return self.fields.changes

    def update_fields(self, obs: Observation, resume: bool = True) -> bool:
        return self.fields.update(obs, self.heave, resume)

    def stats(self) -> dict:
        d = self.fields.d_clips
        if not d:
            return {"field_rebuilds": 0}
        return {"field_rebuilds": len(d), "d_clip": {
            "first": round(d[0], 4), "last": round(d[-1], 4),
            "min": round(min(d), 4), "max": round(max(d), 4)}}

    def box(self, obs: Observation) -> tuple[float, ...]:
        """Bounds of (u, r, w) this step: speed limits intersected with increment limits
        (w's: the vehicle's w_max and w_rate over one planner step)."""
        p, hv = self.params, self.heave
        up, rp, wp = obs.u_prev, obs.r_prev, obs.w_prev
        u_lo = min(max(0.0, up + p.du_min), p.u_max)
        u_hi = max(min(p.u_max, up + p.du_max), u_lo)
        r_lo = min(max(-p.r_max, rp - p.dr_max), p.r_max)
        r_hi = max(min(p.r_max, rp + p.dr_max), r_lo)
        dw = hv.w_rate * p.dt
        w_lo = min(max(-hv.w_max, wp - dw), hv.w_max)
        w_hi = max(min(hv.w_max, wp + dw), w_lo)
        return u_lo, u_hi, r_lo, r_hi, w_lo, w_hi

    def problem(self, obs: Observation) -> ev3.Problem:
        """The step's evaluation inputs (the numpy reference's form)."""
        p = self.params
        f = self.fields
        current = ((*obs.current, obs.current_z) if p.current_aware else (0.0, 0.0, 0.0))
        return ev3.Problem(obs.x, obs.y, obs.z, obs.psi, obs.t, p.dt, p.horizon, self.grid,
                           f.barrier.h, f.arrival.T, f.barrier.movers, p.Q, p.Qp, p.R, p.Rw,
                           p.gamma, p.heading_weight, p.prediction_time_factor,
                           tuple(float(c) for c in current))

    def sampled(self, obs: Observation, box, arrival: Arrival3D | None = None
                ) -> tuple[ev3.Evaluation3D, int, str | None, int]:
        """The sampled search of the box (compiled, or the numpy reference)."""
        p = self.params
        pb = self.problem(obs)
        if arrival is not None:
            pb = ev3.Problem(**{**vars(pb), "T": arrival.T})
        if p.kernel != "numba":
            return ev3.sampled_numpy(pb, box, p.samples, p.w_samples, p.rescue_samples,
                                     p.no_reversing, p.fallback)
        from planner.planners import _kernel3d as K

        if self._packed is None or self._packed[0] is not pb.movers:
            self._packed = (pb.movers, K.pack_movers(pb.movers))
        cfg = K.config(pb.x, pb.y, pb.z, pb.psi, dt=pb.dt, horizon=pb.horizon, grid=pb.grid,
                       t0=pb.t, mover_time_scale=pb.mover_time_scale, Q=pb.Q, Qp=pb.Qp,
                       R=pb.R, Rw=pb.Rw, gamma=pb.gamma, heading_weight=pb.heading_weight,
                       current=pb.current)
        out = K.sampled(cfg, box, p.samples, p.w_samples, ev3.FINE_SAMPLES,
                        ev3.fine_w(p.w_samples), p.rescue_samples, p.no_reversing,
                        ev3.FEAS_TOL, pb.h, pb.T, self._packed[1], None,
                        max_clearance=p.fallback == "max-clearance")
        u, r, w, X, Y, Z, psi_end, cost, cbf, nr, hmin, h0, tc0, k, fb, iters = out
        return ev3.Evaluation3D(u, r, w, X, Y, Z, psi_end, cost, cbf, nr, hmin, h0, tc0), \
            k, fb, iters

    def step(self, obs: Observation) -> Decision:
        t0 = time.perf_counter()
        updated = self.update_fields(obs)
        t_field = time.perf_counter()
        ev, k, fb, iters = self.sampled(obs, self.box(obs))
        return self._decision(obs, ev, k, fb, iters, self.params.record_candidates, updated,
                              (t_field - t0) * 1e3)

    def inspect(self, obs: Observation) -> Decision:
        """The sampled search at `obs` with every candidate recorded, on the completed
        fields (the run's paused march untouched)."""
        updated = self.update_fields(obs, resume=False)
        ev, k, fb, iters = self.sampled(obs, self.box(obs), self.arrival.complete())
        return self._decision(obs, ev, k, fb, iters, True, updated)

    def _decision(self, obs: Observation, ev: ev3.Evaluation3D, k: int, fb: str | None,
                  iters: int, record: bool, updated: bool, field_ms: float = 0.0
                  ) -> Decision:
        p = self.params
        u, r, w = float(ev.u[k]), float(ev.r[k]), float(ev.w[k])
        if self._steps.shape[0] != p.horizon + 1:
            self._steps = np.arange(p.horizon + 1)
        pred = np.empty((p.horizon + 1, 4))  # columns x, y, psi, z
        pred[:, 0] = ev.X[k]
        pred[:, 1] = ev.Y[k]
        np.multiply(r * p.dt, self._steps, out=pred[:, 2])
        pred[:, 2] += obs.psi
        pred[:, 3] = ev.Z[k]
        cand = None
        if record:
            cand = {
                "x": ev.X.tolist(), "y": ev.Y.tolist(), "z": ev.Z.tolist(),
                "u": ev.u.tolist(), "r": ev.r.tolist(), "w": ev.w.tolist(),
                "cbf_ok": ev.cbf_ok.tolist(),
                "no_reversing_ok": (ev.nr_margin >= -ev3.FEAS_TOL).tolist(),
                "cbf_margin": ev.cbf_margin.tolist(), "h_min": ev.h_min.tolist(),
                "cost": ev.cost.tolist(), "chosen": k,
            }
        status = "optimal" if fb is None else "infeasible"
        return Decision(
            u=u, r=r, w=w, predicted=pred, solver="sampled", solver_status=status,
            iterations=iters, cbf_margin=float(ev.cbf_margin[k]),
            no_reversing_margin=float(ev.nr_margin[k]), h=ev.h0, t_c=ev.tc0, fallback=fb,
            field_updated=updated, field_ms=field_ms, candidates=cand)
