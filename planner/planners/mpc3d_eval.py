"""The 3D MPC step's candidate evaluation in numpy: the reference the compiled kernel
(`_kernel3d.py`) must equal to the bit, and the planner's path without numba's kernel
(`MPCParams.kernel = "numpy"`).

`Evaluation3D` is `mpc_eval.Evaluation` with the vertical speed w and the heights Z;
the choice among candidates is the 2D planner's rule (`mpc_eval.choose`: the cheapest
feasible, then "relax-no-reversing", then the fallback), the search the 2D one with a
third axis: the (u, r, w) box's grid (`samples` u and r values, `w_samples` w values),
a finer grid one coarse step around the best (FINE_SAMPLES u and r values, FINE_W w
values), and, when nothing is feasible, the rescue over the whole box
(`rescue_samples` u and r values).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from planner.planners.mpc_eval import FEAS_TOL, FINE_SAMPLES
from planner.planners.mpc_eval import choose as _choose
from planner.world.grid3d import Grid3D, trilinear

__all__ = ["FEAS_TOL", "FINE_SAMPLES", "FINE_W", "Evaluation3D", "Problem", "choose",
           "evaluate_numpy", "grid_candidates", "sampled_numpy"]
FINE_W = 3  # w values of the refinement (FINE_SAMPLES u and r values)


@dataclass
class Evaluation3D:
    """Every candidate (u, r, w) rolled out and scored: arrays over candidates."""

    u: np.ndarray
    r: np.ndarray
    w: np.ndarray
    X: np.ndarray  # (n, p + 1)
    Y: np.ndarray
    Z: np.ndarray
    psi_end: np.ndarray
    cost: np.ndarray
    cbf_margin: np.ndarray
    nr_margin: np.ndarray
    h_min: np.ndarray
    h0: float
    tc0: float

    @property
    def cbf_ok(self) -> np.ndarray:
        return self.cbf_margin >= -FEAS_TOL

    def feasible(self, no_reversing: bool) -> np.ndarray:
        ok = self.cbf_ok
        return ok & (self.nr_margin >= -FEAS_TOL) if no_reversing else ok

    def concat(self, other: Evaluation3D) -> Evaluation3D:
        names = ("u", "r", "w", "X", "Y", "Z", "psi_end", "cost", "cbf_margin", "nr_margin",
                 "h_min")
        return Evaluation3D(*(np.concatenate([getattr(self, k), getattr(other, k)])
                              for k in names), self.h0, self.tc0)


def choose(ev: Evaluation3D, no_reversing: bool, fallback: str) -> tuple[int, str | None]:
    """The 2D planner's choice (mpc_eval.choose) over a 3D evaluation."""
    return _choose(ev, SimpleNamespace(no_reversing=no_reversing, fallback=fallback))


def grid_candidates(box, n: int, nw: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box (u_lo, u_hi, r_lo, r_hi, w_lo, w_hi) on n x n x nw candidates, w
    outermost, then r, then u (the kernel's order)."""
    W, R, U = np.meshgrid(np.linspace(box[4], box[5], nw), np.linspace(box[2], box[3], n),
                          np.linspace(box[0], box[1], n), indexing="ij")
    return U.ravel(), R.ravel(), W.ravel()


@dataclass(frozen=True)
class Problem:
    """What one step's evaluation reads: the pose, the time, the current, the fields and
    the weights (the kernel's `config` in named form)."""

    x: float
    y: float
    z: float
    psi: float
    t: float
    dt: float
    horizon: int
    grid: Grid3D
    h: np.ndarray
    T: np.ndarray
    movers: list  # barrier3d.MovingTerm3D
    Q: float
    Qp: float
    R: float
    Rw: float
    gamma: float
    heading_weight: float
    mover_time_scale: float = 1.0
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mu: np.ndarray | None = None  # (movers, p + 1) k_sigma inflation, or None


def evaluate_numpy(pb: Problem, u, r, w) -> Evaluation3D:
    """Roll every candidate out over the horizon and score cost and constraints."""
    u, r, w = (np.asarray(a, float) for a in (u, r, w))
    p, dt = pb.horizon, pb.dt
    cx, cy, cz = pb.current
    i = np.arange(p + 1)
    psi_i = pb.psi + r[:, None] * dt * i[None, :]
    n = u.shape[0]
    X, Y, Z = np.empty((n, p + 1)), np.empty((n, p + 1)), np.empty((n, p + 1))
    X[:, 0], Y[:, 0], Z[:, 0] = pb.x, pb.y, pb.z
    np.cumsum((u[:, None] * np.cos(psi_i[:, :-1]) + cx) * dt, axis=1, out=X[:, 1:])
    np.cumsum((u[:, None] * np.sin(psi_i[:, :-1]) + cy) * dt, axis=1, out=Y[:, 1:])
    np.cumsum(np.broadcast_to(((w + cz) * dt)[:, None], (n, p)), axis=1, out=Z[:, 1:])
    X[:, 1:] += pb.x
    Y[:, 1:] += pb.y
    Z[:, 1:] += pb.z
    g = pb.grid
    H = trilinear(pb.h, g, X, Y, Z)
    if pb.movers:
        times = pb.t + pb.mover_time_scale * (dt * i)
        for j, m in enumerate(pb.movers):
            Hm = m.evaluate(X, Y, Z, times[None, :])
            if pb.mu is not None:
                Hm = (Hm - pb.mu[j]) / (1.0 - pb.mu[j])
            H = np.minimum(H, Hm)
    tc = trilinear(pb.T, g, X[:, 1:], Y[:, 1:], Z[:, 1:])
    tc0 = float(trilinear(pb.T, g, pb.x, pb.y, pb.z))
    cost = pb.Q * tc[:, :-1].sum(axis=1) + pb.Qp * tc[:, -1] + pb.R * (r * r) \
        + pb.Rw * (w * w)
    psi_end = psi_i[:, -1]
    if pb.heading_weight > 0:
        e = g.res
        xe, ye, ze = X[:, -1], Y[:, -1], Z[:, -1]
        gx = trilinear(pb.T, g, xe + e, ye, ze) - trilinear(pb.T, g, xe - e, ye, ze)
        gy = trilinear(pb.T, g, xe, ye + e, ze) - trilinear(pb.T, g, xe, ye - e, ze)
        norm = np.hypot(gx, gy)
        norm = np.where(norm > 0, norm, 1.0)
        cos = np.cos(psi_end) * (-gx / norm) + np.sin(psi_end) * (-gy / norm)
        cost = cost + pb.heading_weight * (1.0 - cos)
    cbf = (H[:, 1:] - (1.0 - pb.gamma) * H[:, :-1]).min(axis=1)
    return Evaluation3D(u, r, w, X, Y, Z, psi_end, cost, cbf, tc0 - tc[:, -1],
                        H[:, 1:].min(axis=1), float(H[0, 0]), tc0)


def sampled_numpy(pb: Problem, box, samples: int, w_samples: int, rescue_samples: int,
                  no_reversing: bool, fallback: str
                  ) -> tuple[Evaluation3D, int, str | None, int]:
    """The reference sampled search (what `_kernel3d.sampled` must equal)."""
    ev = evaluate_numpy(pb, *grid_candidates(box, samples, w_samples))
    k, fb = choose(ev, no_reversing, fallback)
    du = (box[1] - box[0]) / (samples - 1)
    dr = (box[3] - box[2]) / (samples - 1)
    dw = (box[5] - box[4]) / (w_samples - 1) if w_samples > 1 else 0.0
    if not (du > 0 or dr > 0 or dw > 0):
        return ev, k, fb, 1
    fine = (max(box[0], ev.u[k] - du), min(box[1], ev.u[k] + du),
            max(box[2], ev.r[k] - dr), min(box[3], ev.r[k] + dr),
            max(box[4], ev.w[k] - dw), min(box[5], ev.w[k] + dw))
    ev = ev.concat(evaluate_numpy(pb, *grid_candidates(fine, FINE_SAMPLES, fine_w(w_samples))))
    k, fb = choose(ev, no_reversing, fallback)
    if fb is None or not rescue_samples:
        return ev, k, fb, 2
    ev = ev.concat(evaluate_numpy(pb, *grid_candidates(box, rescue_samples, w_samples)))
    k, fb = choose(ev, no_reversing, fallback)
    return ev, k, fb, 3


def fine_w(w_samples: int) -> int:
    """w values of the fine grid: FINE_W, or one when the box has one w value."""
    return FINE_W if w_samples > 1 else 1
