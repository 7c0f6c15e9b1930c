"""The compiled MPC step: rollout, bilinear look-ups, constraint margins and scoring of
every sampled candidate (u, r) fused into one numba kernel (`cache=True`).

It computes exactly what `NumpyEvaluator.evaluate` (planner/planners/mpc_eval.py)
computes, in the same floating-point order (Euler steps summed as numpy's cumsum, the
objective's sum of t_c as numpy's pairwise summation, the same clamped bilinear
arithmetic), so both paths choose the same candidate at every step;
tests/planner/planners/test_kernel.py checks that on every bundled scenario. numba is
optional: this module is imported on the first compiled step only (importing numba costs
startup time), and without numba the planner keeps the numpy path (`MPCParams.kernel`).

Inputs, all float64 unless said: the pose (x, y, psi) in m, m, rad; candidates u (m/s)
and r (rad/s), shape (n,); the static grids h and T (ny, nx) with origin (x0, y0) and
spacing res (m); the movers packed as one flat array `m_h` with per-mover offset, shape,
origin, spacing and velocity, and their k_sigma inflation `m_mu` (movers, p + 1) for
estimated movers (`MPCParams.k_sigma`); `t0` the step's time (s) and `m_time_scale` the
multiplier of the predicted step offsets in the movers' look-ups (1 = translate,
0 = static); the water current (cx, cy) in m/s added to every predicted step's velocity.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def _block_sum(a, start, n):  # numpy's pairwise_sum for n <= 128 (8 accumulators)
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[start + i]
        return res
    r0 = a[start]
    r1 = a[start + 1]
    r2 = a[start + 2]
    r3 = a[start + 3]
    r4 = a[start + 4]
    r5 = a[start + 5]
    r6 = a[start + 6]
    r7 = a[start + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[start + i]
        r1 += a[start + i + 1]
        r2 += a[start + i + 2]
        r3 += a[start + i + 3]
        r4 += a[start + i + 4]
        r5 += a[start + i + 5]
        r6 += a[start + i + 6]
        r7 += a[start + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


def _pairwise_sum(a, start, n):
    """sum(a[start:start + n]) in numpy's pairwise order, so sums are bit-identical.
    Beyond 128 numpy halves recursively; done here with an explicit stack (numba's
    cache cannot reload recursive functions)."""
    if n <= 128:
        return _block_sum(a, start, n)
    task = np.empty((64, 3), np.int64)  # (start, n, combine?) ; depth <= log2(n)
    vals = np.empty(64)
    nt = 1
    nv = 0
    task[0, 0] = start
    task[0, 1] = n
    task[0, 2] = 0
    while nt > 0:
        nt -= 1
        s, m, combine = task[nt, 0], task[nt, 1], task[nt, 2]
        if combine:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
        elif m <= 128:
            vals[nv] = _block_sum(a, s, m)
            nv += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            task[nt] = (s, m, 1)
            task[nt + 1] = (s + m2, m - m2, 0)
            task[nt + 2] = (s, m2, 0)
            nt += 3
    return vals[0]


def _bilinear(flat, off, ny, nx, x0, y0, res, x, y):  # = planner.world.interp.bilinear
    fx = min(max((x - x0) / res, 0.0), nx - 1.0)
    fy = min(max((y - y0) / res, 0.0), ny - 1.0)
    ix = min(int(fx), nx - 2)
    iy = min(int(fy), ny - 2)
    wx = fx - ix
    wy = fy - iy
    i = off + iy * nx + ix
    v0 = flat[i] * (1 - wx) + flat[i + 1] * wx
    v1 = flat[i + nx] * (1 - wx) + flat[i + nx + 1] * wx
    return v0 * (1 - wy) + v1 * wy


# cfg layout (float64): the pose, the rollout, the grid, the movers' clock, the weights
_X, _Y, _PSI, _DT, _P, _CX, _CY, _X0, _Y0, _RES, _T0, _MTS, _Q, _QP, _R, _GAMMA, _W = range(17)


def _evaluate(cfg, u, r, k0, k1, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
              X, Y, psi_end, cost, cbf, nr, hmin):
    """Fill rows k0..k1 of X, Y (n, p + 1), psi_end, cost, cbf margin, no-reversing
    margin and lowest predicted h (n,) for candidates u[k], r[k]; return (h at the pose,
    t_c at the pose).
    `m_mu` (movers, p + 1) is each mover's k_sigma inflation at each predicted step
    (shape (0, 0): none), applied as NumpyEvaluator.evaluate does."""
    x, y, psi, dt = cfg[_X], cfg[_Y], cfg[_PSI], cfg[_DT]
    p = int(cfg[_P])
    cx, cy, x0, y0, res = cfg[_CX], cfg[_CY], cfg[_X0], cfg[_Y0], cfg[_RES]
    t0, mts, Q, Qp, R, gamma, w = (cfg[_T0], cfg[_MTS], cfg[_Q], cfg[_QP], cfg[_R],
                                   cfg[_GAMMA], cfg[_W])
    ny, nx = h.shape
    hf = h.ravel()
    tf = T.ravel()
    n_m = m_off.shape[0]
    inflate = m_mu.shape[0] > 0
    tc0 = _bilinear(tf, 0, ny, nx, x0, y0, res, x, y)
    H = np.empty(p + 1)
    tc = np.empty(p)
    cs = np.empty(p)  # cos and sin of the predicted headings, kept while r repeats
    sn = np.empty(p)
    r_trig = math.nan  # the r they belong to (the grids hold runs of one r)
    h0 = 0.0
    e = res
    for k in range(k0, k1):
        uk = u[k]
        rk = r[k]
        if not rk == r_trig:  # the same expression per r: identical bits
            for i in range(p):
                psi_i = psi + rk * dt * i
                cs[i] = math.cos(psi_i)
                sn[i] = math.sin(psi_i)
            r_trig = rk
        ax = 0.0
        ay = 0.0
        X[k, 0] = x
        Y[k, 0] = y
        for i in range(p):
            ax += (uk * cs[i] + cx) * dt  # + 0.0 changes no bit of a sum
            ay += (uk * sn[i] + cy) * dt
            X[k, i + 1] = ax + x
            Y[k, i + 1] = ay + y
        for i in range(p + 1):
            xi = X[k, i]
            yi = Y[k, i]
            hv = _bilinear(hf, 0, ny, nx, x0, y0, res, xi, yi)
            if n_m:
                t = t0 + mts * (dt * i)
                for j in range(n_m):
                    mv = _bilinear(m_h, m_off[j], m_shape[j, 0], m_shape[j, 1],
                                   m_origin[j, 0], m_origin[j, 1], m_origin[j, 2],
                                   xi - m_vel[j, 0] * t, yi - m_vel[j, 1] * t)
                    if inflate:  # = (Hm - mu[j]) / (1.0 - mu[j]) in the reference
                        mj = m_mu[j, i]
                        mv = (mv - mj) / (1.0 - mj)
                    hv = min(hv, mv)
            H[i] = hv
            if i > 0:
                tc[i - 1] = _bilinear(tf, 0, ny, nx, x0, y0, res, xi, yi)
        if k == k0:
            h0 = H[0]
        c = Q * _pairwise_sum(tc, 0, p - 1) + Qp * tc[p - 1] + R * (rk * rk)
        pe = psi + rk * dt * p
        psi_end[k] = pe
        if w > 0:
            xe = X[k, p]
            ye = Y[k, p]
            gx = (_bilinear(tf, 0, ny, nx, x0, y0, res, xe + e, ye)
                  - _bilinear(tf, 0, ny, nx, x0, y0, res, xe - e, ye))
            gy = (_bilinear(tf, 0, ny, nx, x0, y0, res, xe, ye + e)
                  - _bilinear(tf, 0, ny, nx, x0, y0, res, xe, ye - e))
            norm = math.hypot(gx, gy)
            if not norm > 0:
                norm = 1.0
            cos = math.cos(pe) * (-gx / norm) + math.sin(pe) * (-gy / norm)
            c = c + w * (1.0 - cos)
        cost[k] = c
        m = math.inf
        lo = math.inf
        for i in range(p):
            m = min(m, H[i + 1] - (1.0 - gamma) * H[i])
            lo = min(lo, H[i + 1])
        cbf[k] = m
        hmin[k] = lo
        nr[k] = tc0 - tc[p - 1]
    return h0, tc0


def _linspace(a, b, num, i):  # = np.linspace(a, b, num)[i]
    if i == num - 1:
        return b
    step = (b - a) / (num - 1)
    if step == 0:
        return i / (num - 1) * (b - a) + a
    return i * step + a


def _candidates(box, num, u, r, k0):  # = meshgrid of linspaces, raveled, at rows k0..
    for j in range(num):
        rj = _linspace(box[2], box[3], num, j)
        for i in range(num):
            u[k0 + j * num + i] = _linspace(box[0], box[1], num, i)
            r[k0 + j * num + i] = rj


def _choose(cost, cbf, nr, hmin, n, no_reversing, max_clearance, tol):
    """= mpc_eval.choose: (index, fallback 0 none / 1 relax-no-reversing /
    2 least-violation / 3 max-clearance)."""
    best = -1
    for k in range(n):
        if cbf[k] >= -tol and (not no_reversing or nr[k] >= -tol):
            if best < 0 or cost[k] < cost[best]:
                best = k
    if best >= 0:
        return best, 0
    for k in range(n):
        if cbf[k] >= -tol and (best < 0 or cost[k] < cost[best]):
            best = k
    if best >= 0:
        return best, 1
    score = hmin if max_clearance else cbf
    top = score[0]
    for k in range(1, n):
        top = max(top, score[k])
    for k in range(n):
        if score[k] >= top - 1e-12 and (best < 0 or cost[k] < cost[best]):
            best = k
    return best, 3 if max_clearance else 2


def _sampled(cfg, box, num, num_fine, num_rescue, no_reversing, max_clearance, tol, h, T,
             m_h, m_off, m_shape, m_origin, m_vel, m_mu, u, r, X, Y, psi_end, cost, cbf, nr,
             hmin):
    """= NumpyEvaluator.sampled: the box searched on a num x num grid, then on a
    num_fine x num_fine grid one coarse step around the best, then, when no candidate
    is feasible and num_rescue > 0, on a num_rescue x num_rescue grid of the whole box
    (the rescue); returns (candidates used, chosen index, fallback code, iterations,
    h0, tc0)."""
    n = num * num
    _candidates(box, num, u, r, 0)
    h0, tc0 = _evaluate(cfg, u, r, 0, n, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
                        X, Y, psi_end, cost, cbf, nr, hmin)
    k, fb = _choose(cost, cbf, nr, hmin, n, no_reversing, max_clearance, tol)
    du = (box[1] - box[0]) / (num - 1)
    dr = (box[3] - box[2]) / (num - 1)
    if not (du > 0 or dr > 0):
        return n, k, fb, 1, h0, tc0
    fine = np.empty(4)
    fine[0] = max(box[0], u[k] - du)
    fine[1] = min(box[1], u[k] + du)
    fine[2] = max(box[2], r[k] - dr)
    fine[3] = min(box[3], r[k] + dr)
    _candidates(fine, num_fine, u, r, n)
    m = n + num_fine * num_fine
    _evaluate(cfg, u, r, n, m, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
              X, Y, psi_end, cost, cbf, nr, hmin)
    k, fb = _choose(cost, cbf, nr, hmin, m, no_reversing, max_clearance, tol)
    if fb == 0 or num_rescue == 0:
        return m, k, fb, 2, h0, tc0
    _candidates(box, num_rescue, u, r, m)  # the rescue: the whole box, denser
    n3 = m + num_rescue * num_rescue
    _evaluate(cfg, u, r, m, n3, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
              X, Y, psi_end, cost, cbf, nr, hmin)
    k, fb = _choose(cost, cbf, nr, hmin, n3, no_reversing, max_clearance, tol)
    return n3, k, fb, 3, h0, tc0


_block_sum = njit(cache=True, inline="always")(_block_sum)
_pairwise_sum = njit(cache=True)(_pairwise_sum)
_bilinear = njit(cache=True, inline="always")(_bilinear)
_evaluate = njit(cache=True)(_evaluate)
_linspace = njit(cache=True, inline="always")(_linspace)
_candidates = njit(cache=True)(_candidates)
_choose = njit(cache=True)(_choose)
_sampled = njit(cache=True)(_sampled)

FALLBACKS = (None, "relax-no-reversing", "least-violation", "max-clearance")
"""The kernel's fallback codes, named as in the step record."""

_NO_MOVERS = (np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 2), np.int64),
              np.zeros((0, 3)), np.zeros((0, 2)))
_NO_INFLATION = np.zeros((0, 0))


def _margins(mu: np.ndarray | None) -> np.ndarray:
    return _NO_INFLATION if mu is None else np.ascontiguousarray(mu, float)


def pack_movers(movers: list) -> tuple[np.ndarray, ...]:
    """The movers' fields as (flat h, offsets, shapes (k, 2), origins (x0, y0, res),
    velocities (k, 2)) for the kernel."""
    if not movers:
        return _NO_MOVERS
    sizes = [m.h0.size for m in movers]
    flat = np.concatenate([np.ascontiguousarray(m.h0, float).ravel() for m in movers])
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    shape = np.array([m.grid.shape for m in movers], np.int64)
    origin = np.array([(m.grid.x0, m.grid.y0, m.grid.res) for m in movers], float)
    vel = np.array([m.velocity for m in movers], float)
    return flat, off, shape, origin, vel


def config(x: float, y: float, psi: float, *, dt: float, horizon: int, grid, t0: float,
           mover_time_scale: float, Q: float, Qp: float, R: float, gamma: float,
           heading_weight: float, current: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The kernel's scalar inputs as one array (one argument to type, not seventeen)."""
    return np.array([x, y, psi, dt, horizon, current[0], current[1], grid.x0, grid.y0,
                     grid.res, t0, mover_time_scale, Q, Qp, R, gamma, heading_weight], float)


def at_pose(config: np.ndarray, x: float, y: float, psi: float, t0: float,
            current: tuple[float, float]) -> np.ndarray:
    """A copy of `config` at another pose, time and current (the rest kept)."""
    cfg = config.copy()
    cfg[_X], cfg[_Y], cfg[_PSI], cfg[_T0], cfg[_CX], cfg[_CY] = x, y, psi, t0, *current
    return cfg


def _outputs(n: int, horizon: int) -> tuple[np.ndarray, ...]:
    return (np.empty((n, horizon + 1)), np.empty((n, horizon + 1)), np.empty(n),
            np.empty(n), np.empty(n), np.empty(n), np.empty(n))


def evaluate(cfg: np.ndarray, u: np.ndarray, r: np.ndarray, h: np.ndarray, T: np.ndarray,
             movers: tuple, mu: np.ndarray | None = None) -> tuple:
    """Roll out and score candidates (u, r) (n,); returns (X, Y, psi_end, cost,
    cbf_margin, nr_margin, h_min, h0, tc0) as `NumpyEvaluator.evaluate` defines them. `mu`
    (movers, p + 1): the movers' k_sigma inflation (`MPCFields.mover_margins`), or None."""
    u = np.ascontiguousarray(u, float)
    r = np.ascontiguousarray(r, float)
    out = _outputs(u.shape[0], int(cfg[_P]))
    h0, tc0 = _evaluate(cfg, u, r, 0, u.shape[0], np.ascontiguousarray(h, float),
                        np.ascontiguousarray(T, float), *movers, _margins(mu), *out)
    return (*out, h0, tc0)


def sampled(cfg: np.ndarray, box: tuple[float, float, float, float], num: int,
            num_fine: int, num_rescue: int, no_reversing: bool, tol: float, h: np.ndarray,
            T: np.ndarray, movers: tuple, mu: np.ndarray | None = None,
            max_clearance: bool = True) -> tuple:
    """The whole sampled search in the kernel: returns (u, r, X, Y, psi_end, cost,
    cbf_margin, nr_margin, h_min, h0, tc0, k, fallback, iterations) over the candidates
    used (`mu` as in `evaluate`; `num_rescue` 0: no rescue search; `max_clearance`
    False: the "least-violation" fallback, `MPCParams.fallback`)."""
    n = num * num + num_fine * num_fine + num_rescue * num_rescue
    p1 = int(cfg[_P]) + 1
    vec, XY = np.empty((7, n)), np.empty((2, n, p1))  # two blocks, C-contiguous rows
    m, k, fb, iters, h0, tc0 = _sampled(cfg, np.asarray(box, float), num, num_fine,
                                        num_rescue, no_reversing, max_clearance, tol,
                                        np.ascontiguousarray(h, float),
                                        np.ascontiguousarray(T, float), *movers,
                                        _margins(mu), vec[0], vec[1], XY[0], XY[1], *vec[2:])
    (u, r, psi_end, cost, cbf, nr, hmin), (X, Y) = vec[:, :m], XY[:, :m]
    return u, r, X, Y, psi_end, cost, cbf, nr, hmin, h0, tc0, k, FALLBACKS[fb], iters


def warm_up() -> float:
    """Compile both entry points and the simulator's clearance and substep kernels (or
    load them from numba's cache) on a tiny problem; returns the seconds it took.
    `python -m planner.planners._kernel` runs it, so an install (`.ci/setup`) and
    `auv-sandbox serve` pay the first-use compile before a user presses Play."""
    import time

    # the simulator's clearance (planner/world/clearance.py) and substeps (sim/simulation.py)
    from planner.vehicle import _kernel as _vehicle_kernel
    from planner.world import _clearance_kernel
    from planner.world.grid import Grid

    t0 = time.perf_counter()
    grid = Grid.for_map(4.0, 4.0, 0.5)
    h = np.ones(grid.shape)
    T = np.zeros(grid.shape)
    cfg = config(2.0, 2.0, 0.0, dt=0.1, horizon=3, grid=grid, t0=0.0, mover_time_scale=1.0,
                 Q=1.0, Qp=1.0, R=0.1, gamma=0.1, heading_weight=0.0)
    evaluate(cfg, np.zeros(2), np.zeros(2), h, T, _NO_MOVERS)
    sampled(cfg, (0.0, 1.0, -0.1, 0.1), 3, 3, 3, True, 1e-9, h, T, _NO_MOVERS)
    _clearance_kernel.warm_up()
    _vehicle_kernel.warm_up()
    _warm_up_fields()
    return time.perf_counter() - t0


def _warm_up_fields() -> None:
    """The incremental fields' kernels (fields/_distance_kernel.py, fields/_fmm_kernel.py,
    fields/_fmm_finish.py): two scans of a tiny map, the second re-marched (eager and
    lazy T_C)."""
    from planner.fields.arrival_time import goal_phi
    from planner.fields.incremental import IncrementalBarrier
    from planner.fields.incremental_tc import IncrementalArrival
    from planner.world.grid import Grid

    grid = Grid.for_map(12.0, 12.0, 0.5)
    goal = (10.0, 10.0)
    occ = np.zeros(grid.shape, bool)
    occ[4:8, 4:8] = True
    sd = np.where(occ, -np.inf, np.inf)
    phi = goal_phi(grid, goal)[0]
    h, tc = IncrementalBarrier(grid), IncrementalArrival(grid, goal, phi)
    lazy = IncrementalArrival(grid, goal, phi, lazy=True)  # and its read-set kernel
    for _ in range(2):
        h.update(occ, sd)
        tc.update(occ)
        lazy.update(occ, at=(2.0, 2.0, 0.5))
        occ = occ.copy()
        occ[4:8, 8] = True


if __name__ == "__main__":
    print(f"compiled MPC kernel ready in {warm_up():.1f} s")
