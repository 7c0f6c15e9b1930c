"""MPC-FMCBF: the receding-horizon controller of paper eq. 5 (method page, section 3).

With control horizon c = 1 the decision is one velocity (u, r), held over the p-step
prediction. Objective and constraints:

    J = Q sum_{i=1}^{p-1} t_c(x_i) + Qp t_c(x_p) + R r^2  [+ w (1 - cos(psi_p - psi_des))]
    0 <= u <= u_max, |r| <= r_max, u - u_prev in [du_min, du_max], |r - r_prev| <= dr_max
    t_c(x_p) <= t_c(x_0)                                   (no reversing)
    h(x_{i+1}, t_{i+1}) - h(x_i, t_i) >= -gamma h(x_i, t_i), i = 0..p-1  (discrete CBF)

where t_i = t_0 + s i dt is the time at which the movers' fields are looked up: s = 1
("translate", the default: a named cure, movers assumed to keep their velocity) or s = 0
("static", the paper's eq. 5: the field as it is at the step's start).

The bracketed heading term is this project's *heading cure* (a departure from the paper,
method page section 7): with c = 1, u >= 0 and no reversing, a vehicle stopped facing
uphill in t_c can only choose u = 0 and then nothing but R r^2 depends on r, so it never
turns. `psi_des` is the direction of -grad T_C at the horizon's end. `heading_weight=0`
gives the paper's literal formulation (and its deadlocks).

The MPC takes its barrier as a parameter (`build_barrier`), so the comparison planners
(MPC-APFCBF, MPC-DC) differ from this one only in h.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner.fields.arrival_time import EXTEND_CELLS, ArrivalTime, arrival_time, goal_phi
from planner.fields.barrier import BarrierField, fmm_static_barrier, moving_term
from planner.fields.incremental import IncrementalBarrier
from planner.fields.incremental_tc import IncrementalArrival
from planner.planners.base import Decision, Observation, WorldSpec, register
from planner.planners.mpc_params import MPCParams, default_kernel  # noqa: F401 (re-export)
from planner.sensing.sonar import KnownMap
from planner.vehicle.dynamics import rollout
from planner.world.grid import seed_phi
from planner.world.interp import Lookup, bilinear

FEAS_TOL = 1e-9
FINE_SAMPLES = 5  # samples per axis of the refinement around the coarse search's best


@dataclass
class Evaluation:
    """Every candidate (u, r) rolled out and scored: arrays over candidates."""

    u: np.ndarray
    r: np.ndarray
    X: np.ndarray  # (n, p + 1)
    Y: np.ndarray
    psi_end: np.ndarray
    cost: np.ndarray
    cbf_margin: np.ndarray  # min_i h_{i+1} - (1 - gamma) h_i
    nr_margin: np.ndarray  # t_c(now) - t_c(end)
    h_min: np.ndarray  # min_i h_{i+1}: the lowest barrier over the predicted steps
    h0: float
    tc0: float

    @property
    def cbf_ok(self) -> np.ndarray:
        return self.cbf_margin >= -FEAS_TOL

    def concat(self, other: Evaluation) -> Evaluation:
        def cat(a, b):
            return np.concatenate([a, b])

        return Evaluation(
            cat(self.u, other.u), cat(self.r, other.r), cat(self.X, other.X),
            cat(self.Y, other.Y), cat(self.psi_end, other.psi_end), cat(self.cost, other.cost),
            cat(self.cbf_margin, other.cbf_margin), cat(self.nr_margin, other.nr_margin),
            cat(self.h_min, other.h_min), self.h0, self.tc0,
        )

    def feasible(self, no_reversing: bool) -> np.ndarray:
        ok = self.cbf_ok
        return ok & (self.nr_margin >= -FEAS_TOL) if no_reversing else ok


class MPCPlanner:
    """The MPC of eq. 5 over a barrier built by `build_barrier` (FMM here)."""

    name = "mpc-fmcbf"
    Params = MPCParams

    def __init__(self, params: MPCParams, world: WorldSpec):
        self.params = params
        self.world = world
        self.grid = world.grid
        self._phi_goal, _ = goal_phi(self.grid, world.goal)
        self._version: int | None = None
        self._tracks: tuple[tuple[int, int], ...] = ()
        self._tracks_d_clip: float | None = None  # the band the moving terms were built for
        self._estimates: list = []  # per moving term: its tracking.Estimate, or None
        self._mover_cache: dict = {}
        self.arrival: ArrivalTime | None = None
        self.barrier: BarrierField | None = None
        self._casadi = None
        self._incremental: IncrementalBarrier | None = None
        self._incremental_tc: IncrementalArrival | None = None
        self._packed: tuple | None = None  # (movers list, their kernel arrays)
        self._config: tuple | None = None  # (params, mover clock, the kernel's config)
        self._steps = np.arange(params.horizon + 1)  # the predicted steps' indices
        self.fields_version = 0  # bumped whenever a field changes (solver rebuilds key on it)
        self._d_clips: list[float] = []  # the barrier band of every field rebuild (stats)

    # -- fields -------------------------------------------------------------------------
    def build_barrier(self, known: KnownMap) -> BarrierField:
        """The static barrier of the known obstacles (FMM, method page section 2)."""
        if self.params.incremental_fields:
            if self._incremental is None:
                self._incremental = IncrementalBarrier(self.grid, self.params.alpha_clip,
                                                       self.params.d_clip)
            return self._incremental.update(known.occ, known.raster.sd)
        phi = seed_phi(known.occ, known.raster.sd, self.grid.res)
        return fmm_static_barrier(phi, self.grid, self.params.alpha_clip, self.params.d_clip)

    def build_moving_terms(self, tracks: list, d_clip: float) -> list:
        p = self.params
        return [moving_term(m, self.grid.res, d_clip, p.k_v, self._mover_cache) for m in tracks]

    def _tc_cells(self) -> int:
        """How deep T_C is continued into the known obstacles (`tc_inside`)."""
        return EXTEND_CELLS if self.params.tc_inside == "continued" else 0

    def update_fields(self, obs: Observation, resume: bool = True) -> bool:
        """Recompute fields if the known map or the tracked obstacles changed; a lazy T_C
        is then made final where this step reads it (`resume=False`: not, for a look
        that must leave the run as it is)."""
        changed = False
        if obs.known.version != self._version or self.arrival is None:
            if self.params.incremental_fields:
                if self._incremental_tc is None:
                    self._incremental_tc = IncrementalArrival(
                        self.grid, self.world.goal, self._phi_goal, self.params.fmm_order,
                        lazy=self.params.lazy_arrival(), extend_cells=self._tc_cells())
                self.arrival = self._incremental_tc.update(
                    obs.known.occ, self._reach(obs) if self._incremental_tc.lazy else None)
            else:
                self.arrival = arrival_time(obs.known.occ, self.grid, self.world.goal,
                                            self._phi_goal, self.params.fmm_order,
                                            self._tc_cells())
            movers = self.barrier.movers if self.barrier is not None else []
            self.barrier = self.build_barrier(obs.known)
            self.barrier.movers = movers
            self._d_clips.append(float(self.barrier.d_clip))
            self._version = obs.known.version
            changed = True
        if resume and self._incremental_tc is not None and self._incremental_tc.lazy:
            self.arrival = self._incremental_tc.ensure(*self._reach(obs))  # final near
        ids = tuple((m.index, m.estimate.version if m.estimate else 0) for m in obs.tracks)
        if ids != self._tracks or self.barrier.d_clip != self._tracks_d_clip:
            # a track or estimate changed, or the band d_clip did (a scan can change it)
            if any(m.estimate for m in obs.tracks):
                self._mover_cache.clear()  # an estimate moved: its cached march is stale
            self.barrier.movers = self.build_moving_terms(obs.tracks, self.barrier.d_clip)
            self._tracks = ids
            self._tracks_d_clip = self.barrier.d_clip
            changed = True
        self._estimates = [m.estimate for m in obs.tracks]  # the trackers' covariances now
        if changed:
            self.fields_version += 1
        return changed

    def _reach(self, obs: Observation) -> tuple[float, float, float]:
        """(x, y, the farthest a rollout goes this step: u_max and the current predicted,
        over the horizon): where the step reads T_C (the lazy re-march's read set)."""
        p = self.params
        cx, cy = obs.current if p.current_aware else (0.0, 0.0)
        return obs.x, obs.y, (p.u_max + math.hypot(cx, cy)) * p.horizon * p.dt

    def mover_margins(self, t: float) -> np.ndarray | None:
        """The k_sigma inflation of each moving term at each predicted step, in units of
        h: mu[j, i] = min((k_sigma sigma_j(t + i dt) + b_j) / d_clip, 0.9), with sigma_j
        the largest standard deviation of track j's predicted position from the filter's
        current covariance and b_j how far its published outline may be from the current
        estimate (`Estimate.bias`; 0 for movers whose velocity is given). A term's h
        becomes (h - mu) / (1 - mu): its zero level moves out by k_sigma sigma + b and
        h = 1 stays 1. None when nothing is inflated."""
        p = self.params
        if p.k_sigma <= 0 or not any(e is not None for e in self._estimates):
            return None
        ahead = t + p.dt * np.arange(p.horizon + 1)  # the predicted steps' real times
        mu = np.zeros((len(self._estimates), p.horizon + 1))
        for j, est in enumerate(self._estimates):
            if est is not None:
                tau = ahead - est.t
                mu[j] = np.minimum((p.k_sigma * est.position_sigma(tau) + est.bias(tau))
                                   / self.barrier.d_clip, 0.9)
        return mu

    def stats(self) -> dict:
        """The barrier band d_clip (m) over the run's field rebuilds: first, last, min,
        max (it shrinks as the sonar reveals the map), and the rebuild count."""
        d = self._d_clips
        if not d:
            return {"field_rebuilds": 0}
        return {"field_rebuilds": len(d), "d_clip": {
            "first": round(d[0], 4), "last": round(d[-1], 4),
            "min": round(min(d), 4), "max": round(max(d), 4)}}

    def t_c(self, x, y) -> np.ndarray:
        return bilinear(self.arrival.T, self.grid, x, y)

    # -- the optimisation ---------------------------------------------------------------
    def box(self, obs: Observation) -> tuple[float, float, float, float]:
        """Bounds of (u, r) this step: speed limits intersected with increment limits."""
        p = self.params
        up, rp = obs.u_prev, obs.r_prev
        u_lo = min(max(0.0, up + p.du_min), p.u_max)
        u_hi = max(min(p.u_max, up + p.du_max), u_lo)
        r_lo = min(max(-p.r_max, rp - p.dr_max), p.r_max)
        r_hi = max(min(p.r_max, rp + p.dr_max), r_lo)
        return u_lo, u_hi, r_lo, r_hi

    def evaluate(self, obs: Observation, u: np.ndarray, r: np.ndarray) -> Evaluation:
        """Roll every candidate out over the horizon and score cost and constraints
        (the compiled kernel or the numpy reference, `MPCParams.kernel`)."""
        if self.params.kernel == "numba":
            return self.evaluate_compiled(obs, u, r)
        return self.evaluate_numpy(obs, u, r)

    def mover_time_scale(self) -> float:
        """Multiplier of the predicted steps' time offsets in the movers' look-ups
        (`MPCParams.moving_prediction`: 1 translates them, 0 holds them, paper eq. 5)."""
        return self.params.prediction_time_factor

    def _kernel_inputs(self, obs: Observation):
        """The compiled kernel's module, its scalar inputs, the packed movers and their
        k_sigma inflation (None when nothing is inflated)."""
        from planner.planners import _kernel

        p = self.params
        if self._packed is None or self._packed[0] is not self.barrier.movers:
            self._packed = (self.barrier.movers, _kernel.pack_movers(self.barrier.movers))
        mts = self.mover_time_scale()
        if self._config is None or self._config[0] is not p or self._config[1] != mts:
            self._config = (p, mts, _kernel.config(  # what stays from step to step
                0.0, 0.0, 0.0, dt=p.dt, horizon=p.horizon, grid=self.grid, t0=0.0,
                mover_time_scale=mts, Q=p.Q, Qp=p.Qp, R=p.R, gamma=p.gamma,
                heading_weight=p.heading_weight))
        cfg = _kernel.at_pose(self._config[2], obs.x, obs.y, obs.psi, obs.t,
                              obs.current if p.current_aware else (0.0, 0.0))
        return _kernel, cfg, self._packed[1], self.mover_margins(obs.t)

    def evaluate_compiled(self, obs: Observation, u: np.ndarray, r: np.ndarray
                          ) -> Evaluation:
        """`evaluate_numpy` in one compiled kernel (identical results)."""
        kernel, cfg, movers, mu = self._kernel_inputs(obs)
        X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0 = kernel.evaluate(
            cfg, u, r, self.barrier.h, self.arrival.T, movers, mu)
        return Evaluation(np.asarray(u, float), np.asarray(r, float), X, Y, psi_end, cost,
                          cbf, nr, hmin, h0, tc0)

    def evaluate_numpy(self, obs: Observation, u: np.ndarray, r: np.ndarray) -> Evaluation:
        """The reference evaluation in numpy (what the compiled kernel must equal)."""
        p = self.params
        X, Y, PSI = rollout(obs.x, obs.y, obs.psi, u, r, p.dt, p.horizon)
        if p.current_aware and obs.current != (0.0, 0.0):  # drift with the water
            drift = p.dt * np.arange(p.horizon + 1)
            X, Y = X + obs.current[0] * drift, Y + obs.current[1] * drift
        look = Lookup(self.grid, X, Y)
        H = look(self.barrier.h)
        if self.barrier.movers:
            times = obs.t + p.prediction_time_factor * p.dt * np.arange(p.horizon + 1)
            mu = self.mover_margins(obs.t)
            for j, m in enumerate(self.barrier.movers):
                Hm = m.evaluate(X, Y, times[None, :])
                if mu is not None:  # inflate by the position uncertainty (k_sigma)
                    Hm = (Hm - mu[j]) / (1.0 - mu[j])
                H = np.minimum(H, Hm)
        tc = look(self.arrival.T)[:, 1:]
        tc0 = float(self.t_c(obs.x, obs.y))
        cost = p.Q * tc[:, :-1].sum(axis=1) + p.Qp * tc[:, -1] + p.R * r**2
        psi_end = PSI[:, -1]
        if p.heading_weight > 0:
            dx, dy = self.arrival.descent_at(X[:, -1], Y[:, -1])
            cos = np.cos(psi_end) * dx + np.sin(psi_end) * dy
            cost = cost + p.heading_weight * (1.0 - cos)
        cbf = (H[:, 1:] - (1.0 - p.gamma) * H[:, :-1]).min(axis=1)
        return Evaluation(u, r, X, Y, psi_end, cost, cbf, tc0 - tc[:, -1], H[:, 1:].min(axis=1),
                          float(H[0, 0]), tc0)

    def grid_candidates(self, box, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n x n (u, r) candidates spread evenly over the box (u_lo, u_hi, r_lo, r_hi)."""
        u_lo, u_hi, r_lo, r_hi = box
        U, R = np.meshgrid(np.linspace(u_lo, u_hi, n), np.linspace(r_lo, r_hi, n))
        return U.ravel(), R.ravel()

    def choose(self, ev: Evaluation) -> tuple[int, str | None]:
        """Index of the best candidate and the fallback used (None when feasible): the
        cheapest feasible candidate; else the cheapest that keeps the CBF
        ("relax-no-reversing"); else, with `fallback` "max-clearance", the one whose
        lowest predicted h is highest (the most clearance it can keep over the horizon),
        or with "least-violation" the one whose CBF margin is highest (the chain before
        round 4); ties to the cheaper."""
        feas = ev.feasible(self.params.no_reversing)
        if feas.any():
            return int(np.flatnonzero(feas)[np.argmin(ev.cost[feas])]), None
        if ev.cbf_ok.any():
            ok = ev.cbf_ok
            return int(np.flatnonzero(ok)[np.argmin(ev.cost[ok])]), "relax-no-reversing"
        fb = self.params.fallback
        score = ev.h_min if fb == "max-clearance" else ev.cbf_margin
        near = np.flatnonzero(score >= score.max() - 1e-12)
        return int(near[np.argmin(ev.cost[near])]), fb

    def sampled(self, obs: Observation, box) -> tuple[Evaluation, int, str | None, int]:
        """Exhaustive search of the box, then a finer search around the best, then, if
        neither found a feasible candidate, the rescue: the whole box on a
        `rescue_samples` grid (the whole search in the compiled kernel, or the numpy
        reference, `MPCParams.kernel`). Iterations: 1, 2, or 3 when the rescue ran."""
        if self.params.kernel != "numba":
            return self.sampled_numpy(obs, box)
        p = self.params
        kernel, cfg, movers, mu = self._kernel_inputs(obs)
        u, r, X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0, k, fb, iters = kernel.sampled(
            cfg, box, p.samples, FINE_SAMPLES, p.rescue_samples, p.no_reversing, FEAS_TOL,
            self.barrier.h, self.arrival.T, movers, mu,
            max_clearance=p.fallback == "max-clearance")
        return Evaluation(u, r, X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0), k, fb, iters

    def sampled_numpy(self, obs: Observation, box
                      ) -> tuple[Evaluation, int, str | None, int]:
        """The reference sampled search in numpy (what the compiled kernel must equal)."""
        n = self.params.samples
        u, r = self.grid_candidates(box, n)
        ev = self.evaluate(obs, u, r)
        k, fb = self.choose(ev)
        u_lo, u_hi, r_lo, r_hi = box
        du = (u_hi - u_lo) / (n - 1)
        dr = (r_hi - r_lo) / (n - 1)
        if du > 0 or dr > 0:
            fine = (
                max(u_lo, ev.u[k] - du), min(u_hi, ev.u[k] + du),
                max(r_lo, ev.r[k] - dr), min(r_hi, ev.r[k] + dr),
            )
            u2, r2 = self.grid_candidates(fine, FINE_SAMPLES)
            ev = ev.concat(self.evaluate(obs, u2, r2))
            k, fb = self.choose(ev)
            if fb is None or not self.params.rescue_samples:
                return ev, k, fb, 2
            u3, r3 = self.grid_candidates(box, self.params.rescue_samples)  # the rescue
            ev = ev.concat(self.evaluate(obs, u3, r3))
            k, fb = self.choose(ev)
            return ev, k, fb, 3
        return ev, k, fb, 1

    def step(self, obs: Observation) -> Decision:
        t0 = time.perf_counter()
        updated = self.update_fields(obs)
        t_field = time.perf_counter()
        p = self.params
        box = self.box(obs)
        status = "ok"
        iters = 0
        solver = p.solver
        if p.solver == "casadi":
            from planner.planners._casadi_solver import CasadiSolver

            if self._casadi is None:
                self._casadi = CasadiSolver(self)
            ev, k, fb, status, iters = self._casadi.solve(obs, box)
        else:
            ev, k, fb, iters = self.sampled(obs, box)
            status = "optimal" if fb is None else "infeasible"
        return self._decision(obs, ev, k, fb, solver, status, iters, p.record_candidates,
                              updated, (t_field - t0) * 1e3)

    def inspect(self, obs: Observation) -> Decision:
        """The sampled search at `obs` with every candidate recorded, on this planner's own
        fields (for teaching views: what the MPC weighed at a paused step). Nothing else
        of the planner changes."""
        updated = self.update_fields(obs, resume=False)
        lazy = self.arrival
        self.arrival = lazy.complete()  # a lazy map completed on a copy: the run's own
        try:  # paused march advances only at its steps (the run must not depend on a look)
            ev, k, fb, iters = self.sampled(obs, self.box(obs))
        finally:
            self.arrival = lazy
        return self._decision(obs, ev, k, fb, "sampled",
                              "optimal" if fb is None else "infeasible", iters, True, updated)

    def _decision(self, obs: Observation, ev: Evaluation, k: int, fb: str | None,
                  solver: str, status: str, iters: int, record: bool, updated: bool,
                  field_ms: float = 0.0) -> Decision:
        p = self.params
        u, r = float(ev.u[k]), float(ev.r[k])
        if self._steps.shape[0] != p.horizon + 1:
            self._steps = np.arange(p.horizon + 1)
        pred = np.empty((p.horizon + 1, 3))  # columns x, y, psi
        pred[:, 0] = ev.X[k]
        pred[:, 1] = ev.Y[k]
        np.multiply(r * p.dt, self._steps, out=pred[:, 2])  # = psi + r dt i, in place
        pred[:, 2] += obs.psi
        cand = None
        if record:
            cand = {
                "x": ev.X.tolist(), "y": ev.Y.tolist(), "u": ev.u.tolist(), "r": ev.r.tolist(),
                "cbf_ok": ev.cbf_ok.tolist(),
                "no_reversing_ok": (ev.nr_margin >= -FEAS_TOL).tolist(),
                "cbf_margin": ev.cbf_margin.tolist(), "h_min": ev.h_min.tolist(),
                "cost": ev.cost.tolist(), "chosen": k,
            }
        return Decision(
            u=u, r=r, predicted=pred, solver=solver, solver_status=status, iterations=iters,
            cbf_margin=float(ev.cbf_margin[k]), no_reversing_margin=float(ev.nr_margin[k]),
            h=ev.h0, t_c=ev.tc0, fallback=fb, field_updated=updated, field_ms=field_ms,
            candidates=cand,
        )


@register
class FMCBFPlanner(MPCPlanner):
    """MPC-FMCBF: the paper's method."""

    name = "mpc-fmcbf"
