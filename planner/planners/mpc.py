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

import time
from typing import Any

import numpy as np

from planner.fields.arrival_time import ArrivalTime
from planner.fields.barrier import BarrierField, moving_term
from planner.planners.base import Decision, Observation, WorldSpec, register
from planner.planners.mpc_eval import (  # noqa: F401 (re-exported: the MPC's names)
    FEAS_TOL,
    FINE_SAMPLES,
    CompiledEvaluator,
    Evaluation,
    NumpyEvaluator,
    box,
    choose,
    grid_candidates,
)
from planner.planners.mpc_fields import MPCFields, StepFields
from planner.planners.mpc_params import MPCParams, default_kernel  # noqa: F401 (re-export)
from planner.sensing.sonar import KnownMap
from planner.world.interp import bilinear


class MPCPlanner:
    """The MPC of eq. 5 over a barrier built by `build_barrier` (FMM here): its field
    state is an `MPCFields`, its candidates are scored by an evaluator (numpy or
    compiled, `MPCParams.kernel`); this class holds the step itself."""

    name = "mpc-fmcbf"
    Params = MPCParams

    def __init__(self, params: MPCParams, world: WorldSpec):
        self.params = params
        self.world = world
        self.grid = world.grid
        self._mover_cache: dict = {}  # the movers' terms, by the variants' own keys
        self.fields = MPCFields(world, self.build_barrier, self.build_moving_terms,
                                self._mover_cache)
        self._evaluators: dict[str, Any] = {}
        self._casadi = None
        self._steps = np.arange(params.horizon + 1)  # the predicted steps' indices

    # -- fields: the state is MPCFields'; how h is built is the variant's ----------------
    @property
    def arrival(self) -> ArrivalTime | None:
        return self.fields.arrival

    @property
    def barrier(self) -> BarrierField | None:
        return self.fields.barrier

    @property
    def fields_version(self) -> int:
        """Bumped whenever a field changes (the CasADi NLP is rebuilt on it)."""
        return self.fields.changes

    def build_barrier(self, known: KnownMap) -> BarrierField:
        """The static barrier of the known obstacles (FMM, method page section 2)."""
        return self.fields.fmm_barrier(known, self.params)

    def build_moving_terms(self, tracks: list, d_clip: float) -> list:
        p = self.params
        return [moving_term(m, self.grid.res, d_clip, p.k_v, self._mover_cache) for m in tracks]

    def update_fields(self, obs: Observation, resume: bool = True) -> bool:
        """Recompute fields if the known map or the tracked obstacles changed (see
        `MPCFields.update`)."""
        return self.fields.update(obs, self.params, resume)

    def mover_margins(self, t: float) -> np.ndarray | None:
        """The movers' k_sigma inflation at the predicted steps (`MPCFields`)."""
        return self.fields.mover_margins(t, self.params)

    def stats(self) -> dict:
        return self.fields.stats()

    def t_c(self, x, y) -> np.ndarray:
        return bilinear(self.arrival.T, self.grid, x, y)

    # -- the optimisation: the evaluators' -----------------------------------------------
    def evaluator(self, kernel: str | None = None) -> NumpyEvaluator | CompiledEvaluator:
        """The evaluator of `kernel` (default `MPCParams.kernel`), made on first use."""
        kernel = kernel or self.params.kernel
        ev = self._evaluators.get(kernel)
        if ev is None:
            ev = self._evaluators[kernel] = (CompiledEvaluator(self.grid) if kernel == "numba"
                                             else NumpyEvaluator(self.grid))
        return ev

    def box(self, obs: Observation) -> tuple[float, float, float, float]:
        """Bounds of (u, r) this step: speed limits intersected with increment limits."""
        return box(obs, self.params)

    def grid_candidates(self, bounds, n: int) -> tuple[np.ndarray, np.ndarray]:
        return grid_candidates(bounds, n)

    def choose(self, ev: Evaluation) -> tuple[int, str | None]:
        return choose(ev, self.params)

    def evaluate(self, obs: Observation, u: np.ndarray, r: np.ndarray,
                 f: StepFields | None = None) -> Evaluation:
        """Roll every candidate out over the horizon and score cost and constraints on
        this step's fields (the compiled kernel or the numpy reference)."""
        f = f or self.fields.at(obs.t, self.params)
        return self.evaluator().evaluate(obs, u, r, f, self.params)

    def sampled(self, obs: Observation, bounds, f: StepFields | None = None
                ) -> tuple[Evaluation, int, str | None, int]:
        """The sampled search of the box (coarse, fine, and the rescue when nothing is
        feasible; `NumpyEvaluator.sampled`). Iterations: 1, 2, or 3 with the rescue."""
        f = f or self.fields.at(obs.t, self.params)
        return self.evaluator().sampled(obs, bounds, f, self.params)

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
        # a lazy map completed on a copy: the run's own paused march advances only at
        # its steps (the run must not depend on a look)
        f = self.fields.at(obs.t, self.params, arrival=self.arrival.complete())
        ev, k, fb, iters = self.sampled(obs, self.box(obs), f)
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
