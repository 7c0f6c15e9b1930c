"""The CasADi solver for the MPC step: the same constraint set as the sampled search,
as a small NLP in (u, r) over linear interpolants with the grids embedded.

The NLP is rebuilt only when a field changes (the planner's `fields_version`); the
pose, t_c(now) and the time enter as parameters, so moving obstacles cost no rebuild.
Every returned point is checked against bounds and constraints by the numpy evaluator
(solvers return infeasible points when they fail); a point that fails the check is
replaced by the sampled search's answer and the step record says so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from planner.planners.base import Observation
    from planner.planners.mpc import Evaluation, MPCPlanner


def _interp(name: str, grid, values: np.ndarray) -> ca.Function:
    # CasADi wants the values with the first grid axis (x) fastest: C order of (ny, nx).
    return ca.interpolant(name, "linear", [grid.xs, grid.ys], np.ascontiguousarray(values).ravel())


class CasadiSolver:
    def __init__(self, mpc: MPCPlanner):
        self.mpc = mpc
        self._version = -1
        self._solver = None
        self.builds = 0

    def _build(self) -> None:
        mpc = self.mpc
        p = mpc.params
        g = mpc.grid
        tc_f = _interp("tc", g, mpc.arrival.T)
        h_f = _interp("h", g, mpc.barrier.h)
        movers = [(_interp(f"m{m.index}", m.grid, m.h0), m) for m in mpc.barrier.movers]

        w = ca.MX.sym("w", 2)
        par = ca.MX.sym("par", 5)  # x0, y0, psi0, tc0, t0
        u, r = w[0], w[1]
        x, y, psi = par[0], par[1], par[2]
        n = p.horizon

        def clamp(v, lo, hi):
            return ca.fmin(ca.fmax(v, lo), hi)

        def point(grid, px, py):
            return ca.vertcat(
                clamp(px, grid.xs[0], grid.xs[-1]), clamp(py, grid.ys[0], grid.ys[-1])
            )

        def barrier(px, py, t):
            hv = h_f(point(g, px, py))
            for f, m in movers:
                hv = ca.fmin(hv, f(point(m.grid, px - m.velocity[0] * t, py - m.velocity[1] * t)))
            return hv

        hs = [barrier(x, y, par[4])]
        cost = 0
        for i in range(1, n + 1):
            x = x + u * ca.cos(psi) * p.dt
            y = y + u * ca.sin(psi) * p.dt
            psi = psi + r * p.dt
            tci = tc_f(point(g, x, y))
            cost += (p.Q if i < n else p.Qp) * tci
            hs.append(barrier(x, y, par[4] + p.prediction_time_factor * i * p.dt))
        cost += p.R * r**2
        if p.heading_weight > 0:  # the same central differences as ArrivalTime.descent_at
            e = g.res
            dx = tc_f(point(g, x - e, y)) - tc_f(point(g, x + e, y))
            dy = tc_f(point(g, x, y - e)) - tc_f(point(g, x, y + e))
            cos = (ca.cos(psi) * dx + ca.sin(psi) * dy) / ca.sqrt(dx**2 + dy**2 + 1e-18)
            cost += p.heading_weight * (1 - cos)
        gs = [hs[i + 1] - (1 - p.gamma) * hs[i] for i in range(n)]
        if p.no_reversing:
            gs.append(par[3] - tci)
        nlp = {"x": w, "p": par, "f": cost, "g": ca.vertcat(*gs)}
        if p.casadi_method == "ipopt":
            opts = {
                "ipopt.max_iter": p.max_iter, "ipopt.print_level": 0, "ipopt.sb": "yes",
                "print_time": False, "error_on_fail": False,
            }
        else:
            opts = {
                "qpsol": "qrqp", "max_iter": p.max_iter, "print_header": False,
                "hessian_approximation": "limited-memory",
                "print_iteration": False, "print_time": False, "print_status": False,
                "error_on_fail": False,
                "qpsol_options": {"print_iter": False, "print_header": False, "max_iter": 50,
                                  "print_info": False, "error_on_fail": False},
            }
        self._solver = ca.nlpsol("mpc", p.casadi_method, nlp, opts)
        self._ng = len(gs)
        self._version = mpc.fields_version
        self.builds += 1

    def solve(self, obs: Observation, box) -> tuple[Evaluation, int, str | None, str, int]:
        """(evaluation, chosen index, fallback, solver status, iterations)."""
        mpc = self.mpc
        if self._version != mpc.fields_version:
            self._build()
        u_lo, u_hi, r_lo, r_hi = box
        # A coarse sampled guess both warm-starts the NLP and backs it up.
        guess_ev = mpc.evaluate(obs, *mpc._grid_candidates(box, 5))
        kg, _ = mpc.choose(guess_ev)
        tc0 = guess_ev.tc0
        sol = self._solver(
            x0=[guess_ev.u[kg], guess_ev.r[kg]], lbx=[u_lo, r_lo], ubx=[u_hi, r_hi],
            lbg=np.zeros(self._ng), ubg=np.full(self._ng, np.inf),
            p=[obs.x, obs.y, obs.psi, tc0, obs.t],
        )
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", 0))
        w = np.asarray(sol["x"]).ravel()
        in_box = (u_lo - 1e-9 <= w[0] <= u_hi + 1e-9) and (r_lo - 1e-9 <= w[1] <= r_hi + 1e-9)
        if in_box:
            w = np.array([min(max(w[0], u_lo), u_hi), min(max(w[1], r_lo), r_hi)])
            ev = mpc.evaluate(obs, w[:1], w[1:])
            if ev.feasible(mpc.params.no_reversing)[0]:
                return ev, 0, None, status, iters
        # The NLP's point breaks a bound or a constraint: take the sampled search's.
        ev, k, fb, _ = mpc.sampled(obs, box)
        why = "out-of-bounds" if not in_box else "infeasible"
        return ev, k, fb, f"{status}; returned point {why}, sampled search used", iters
