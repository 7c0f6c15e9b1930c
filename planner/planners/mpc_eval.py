"""The MPC's evaluators: every candidate (u, r) rolled out over the horizon and scored
against eq. 5 on one step's fields, and the sampled search that picks one.

`NumpyEvaluator` is the reference; `CompiledEvaluator` does the same in one compiled
call (planner/planners/_kernel.py, numba) and chooses the same (u, r) at every step
(tests/planner/planners/test_kernel.py). Both read the step's fields (`StepFields`) and
the parameters they are given, and keep nothing of a run but the compiled kernel's
packed inputs. `choose`, `grid_candidates` and `box` are the search's rules, shared by
both and by the CasADi solver's re-check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.planners.base import Observation
from planner.planners.mpc_fields import StepFields
from planner.vehicle.dynamics import rollout
from planner.world.grid import Grid
from planner.world.interp import Lookup, bilinear

FEAS_TOL = 1e-9
FINE_SAMPLES = 5  # samples per axis of the refinement around the coarse search's best

Box = tuple[float, float, float, float]  # u_lo, u_hi, r_lo, r_hi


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


def box(obs: Observation, p: Any) -> Box:
    """Bounds of (u, r) this step: speed limits intersected with increment limits."""
    up, rp = obs.u_prev, obs.r_prev
    u_lo = min(max(0.0, up + p.du_min), p.u_max)
    u_hi = max(min(p.u_max, up + p.du_max), u_lo)
    r_lo = min(max(-p.r_max, rp - p.dr_max), p.r_max)
    r_hi = max(min(p.r_max, rp + p.dr_max), r_lo)
    return u_lo, u_hi, r_lo, r_hi


def grid_candidates(bounds: Box, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n x n (u, r) candidates spread evenly over the box (u_lo, u_hi, r_lo, r_hi)."""
    u_lo, u_hi, r_lo, r_hi = bounds
    U, R = np.meshgrid(np.linspace(u_lo, u_hi, n), np.linspace(r_lo, r_hi, n))
    return U.ravel(), R.ravel()


def choose(ev: Evaluation, p: Any) -> tuple[int, str | None]:
    """Index of the best candidate and the fallback used (None when feasible): the
    cheapest feasible candidate; else the cheapest that keeps the CBF
    ("relax-no-reversing"); else, with `fallback` "max-clearance", the one whose
    lowest predicted h is highest (the most clearance it can keep over the horizon),
    or with "least-violation" the one whose CBF margin is highest (the chain before
    round 4); ties to the cheaper."""
    feas = ev.feasible(p.no_reversing)
    if feas.any():
        return int(np.flatnonzero(feas)[np.argmin(ev.cost[feas])]), None
    if ev.cbf_ok.any():
        ok = ev.cbf_ok
        return int(np.flatnonzero(ok)[np.argmin(ev.cost[ok])]), "relax-no-reversing"
    fb = p.fallback
    score = ev.h_min if fb == "max-clearance" else ev.cbf_margin
    near = np.flatnonzero(score >= score.max() - 1e-12)
    return int(near[np.argmin(ev.cost[near])]), fb


class NumpyEvaluator:
    """The reference evaluation and sampled search in numpy (what the compiled kernel
    must equal)."""

    def __init__(self, grid: Grid):
        self.grid = grid

    def evaluate(self, obs: Observation, u: np.ndarray, r: np.ndarray, f: StepFields,
                 p: Any) -> Evaluation:
        X, Y, PSI = rollout(obs.x, obs.y, obs.psi, u, r, p.dt, p.horizon)
        if p.current_aware and obs.current != (0.0, 0.0):  # drift with the water
            drift = p.dt * np.arange(p.horizon + 1)
            X, Y = X + obs.current[0] * drift, Y + obs.current[1] * drift
        look = Lookup(self.grid, X, Y)
        H = look(f.barrier.h)
        if f.barrier.movers:
            times = obs.t + p.prediction_time_factor * p.dt * np.arange(p.horizon + 1)
            mu = f.margins
            for j, m in enumerate(f.barrier.movers):
                Hm = m.evaluate(X, Y, times[None, :])
                if mu is not None:  # inflate by the position uncertainty (k_sigma)
                    Hm = (Hm - mu[j]) / (1.0 - mu[j])
                H = np.minimum(H, Hm)
        tc = look(f.arrival.T)[:, 1:]
        tc0 = float(bilinear(f.arrival.T, self.grid, obs.x, obs.y))
        cost = p.Q * tc[:, :-1].sum(axis=1) + p.Qp * tc[:, -1] + p.R * r**2
        psi_end = PSI[:, -1]
        if p.heading_weight > 0:
            dx, dy = f.arrival.descent_at(X[:, -1], Y[:, -1])
            cos = np.cos(psi_end) * dx + np.sin(psi_end) * dy
            cost = cost + p.heading_weight * (1.0 - cos)
        cbf = (H[:, 1:] - (1.0 - p.gamma) * H[:, :-1]).min(axis=1)
        return Evaluation(u, r, X, Y, psi_end, cost, cbf, tc0 - tc[:, -1], H[:, 1:].min(axis=1),
                          float(H[0, 0]), tc0)

    def sampled(self, obs: Observation, bounds: Box, f: StepFields, p: Any
                ) -> tuple[Evaluation, int, str | None, int]:
        """Exhaustive search of the box, then a finer search around the best, then, if
        neither found a feasible candidate, the rescue: the whole box on a
        `rescue_samples` grid. Iterations: 1, 2, or 3 when the rescue ran."""
        n = p.samples
        u, r = grid_candidates(bounds, n)
        ev = self.evaluate(obs, u, r, f, p)
        k, fb = choose(ev, p)
        u_lo, u_hi, r_lo, r_hi = bounds
        du = (u_hi - u_lo) / (n - 1)
        dr = (r_hi - r_lo) / (n - 1)
        if du > 0 or dr > 0:
            fine = (
                max(u_lo, ev.u[k] - du), min(u_hi, ev.u[k] + du),
                max(r_lo, ev.r[k] - dr), min(r_hi, ev.r[k] + dr),
            )
            u2, r2 = grid_candidates(fine, FINE_SAMPLES)
            ev = ev.concat(self.evaluate(obs, u2, r2, f, p))
            k, fb = choose(ev, p)
            if fb is None or not p.rescue_samples:
                return ev, k, fb, 2
            u3, r3 = grid_candidates(bounds, p.rescue_samples)  # the rescue
            ev = ev.concat(self.evaluate(obs, u3, r3, f, p))
            k, fb = choose(ev, p)
            return ev, k, fb, 3
        return ev, k, fb, 1


class CompiledEvaluator:
    """`NumpyEvaluator` in one compiled kernel call a step (identical results). It keeps
    the movers packed for the kernel and the kernel's step-to-step configuration."""

    def __init__(self, grid: Grid):
        self.grid = grid
        self._packed: tuple | None = None  # (movers list, their kernel arrays)
        self._config: tuple | None = None  # (params, mover clock, the kernel's config)

    def _inputs(self, obs: Observation, f: StepFields, p: Any):
        """The compiled kernel's module, its scalar inputs and the packed movers."""
        from planner.planners import _kernel

        if self._packed is None or self._packed[0] is not f.barrier.movers:
            self._packed = (f.barrier.movers, _kernel.pack_movers(f.barrier.movers))
        mts = p.prediction_time_factor
        if self._config is None or self._config[0] is not p or self._config[1] != mts:
            self._config = (p, mts, _kernel.config(  # what stays from step to step
                0.0, 0.0, 0.0, dt=p.dt, horizon=p.horizon, grid=self.grid, t0=0.0,
                mover_time_scale=mts, Q=p.Q, Qp=p.Qp, R=p.R, gamma=p.gamma,
                heading_weight=p.heading_weight))
        cfg = _kernel.at_pose(self._config[2], obs.x, obs.y, obs.psi, obs.t,
                              obs.current if p.current_aware else (0.0, 0.0))
        return _kernel, cfg, self._packed[1]

    def evaluate(self, obs: Observation, u: np.ndarray, r: np.ndarray, f: StepFields,
                 p: Any) -> Evaluation:
        kernel, cfg, movers = self._inputs(obs, f, p)
        X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0 = kernel.evaluate(
            cfg, u, r, f.barrier.h, f.arrival.T, movers, f.margins)
        return Evaluation(np.asarray(u, float), np.asarray(r, float), X, Y, psi_end, cost,
                          cbf, nr, hmin, h0, tc0)

    def sampled(self, obs: Observation, bounds: Box, f: StepFields, p: Any
                ) -> tuple[Evaluation, int, str | None, int]:
        """`NumpyEvaluator.sampled`, the whole search in the kernel."""
        kernel, cfg, movers = self._inputs(obs, f, p)
        u, r, X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0, k, fb, iters = kernel.sampled(
            cfg, bounds, p.samples, FINE_SAMPLES, p.rescue_samples, p.no_reversing, FEAS_TOL,
            f.barrier.h, f.arrival.T, movers, f.margins,
            max_clearance=p.fallback == "max-clearance")
        return Evaluation(u, r, X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0), k, fb, iters
