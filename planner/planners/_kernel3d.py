"""The compiled MPC step of a 3D world: rollout, trilinear look-ups, constraint margins
and scoring of every sampled candidate (u, r, w) in one numba kernel (`cache=True`),
`_kernel.py`'s 2D step with depth (issue 22).

It computes exactly what `planner.planners.mpc3d_eval.evaluate_numpy` computes, in the same
floating-point order (the Euler steps summed as numpy's cumsum of (u cos psi_i + cx) dt
and (w + cz) dt, the objective's sum of t_c as numpy's pairwise summation, the clamped
trilinear arithmetic of `planner.world.grid3d.trilinear`), so both choose the same
candidate at every step (tests/planner/planners/test_kernel3d.py).

The vehicle plans on kinematics, as in 2D: x' = u cos psi + cx, y' = u sin psi + cy,
z' = w + cz, psi' = r, (u, r, w) held over the horizon (c = 1). The objective adds
`Rw w^2` to eq. 5's; the CBF and no-reversing constraints read h and t_c on the 3D
grid; the heading cure looks at the horizontal part of -grad t_c. Candidates are the
box's grid with w outermost, then r, then u (`candidates`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.planners._kernel import FALLBACKS, _choose, _linspace, _pairwise_sum

# cfg layout (float64)
(_X, _Y, _Z, _PSI, _DT, _P, _CX, _CY, _CZ, _X0, _Y0, _Z0, _RES, _DZ, _T0, _MTS, _Q, _QP,
 _R, _RW, _GAMMA, _W) = range(22)
NCFG = 22


@njit(cache=True, inline="always")
def _trilinear(flat, off, nz, ny, nx, x0, y0, z0, res, dz, x, y, z):
    """= planner.world.grid3d.trilinear (clamped; x, then y, then z)."""
    fx = min(max((x - x0) / res, 0.0), nx - 1.0)
    fy = min(max((y - y0) / res, 0.0), ny - 1.0)
    fz = min(max((z - z0) / dz, 0.0), nz - 1.0)
    ix = min(int(fx), nx - 2)
    iy = min(int(fy), ny - 2)
    iz = min(int(fz), nz - 2)
    wx = fx - ix
    wy = fy - iy
    wz = fz - iz
    i = off + (iz * ny + iy) * nx + ix
    v0 = flat[i] * (1 - wx) + flat[i + 1] * wx
    v1 = flat[i + nx] * (1 - wx) + flat[i + nx + 1] * wx
    p0 = v0 * (1 - wy) + v1 * wy
    j = i + ny * nx
    v0 = flat[j] * (1 - wx) + flat[j + 1] * wx
    v1 = flat[j + nx] * (1 - wx) + flat[j + nx + 1] * wx
    p1 = v0 * (1 - wy) + v1 * wy
    return p0 * (1 - wz) + p1 * wz


@njit(cache=True, inline="always")
def _trilinear2(a, b, nz, ny, nx, x0, y0, z0, res, dz, x, y, z):
    """(_trilinear of a, _trilinear of b) at one point: the weights and corners once."""
    fx = min(max((x - x0) / res, 0.0), nx - 1.0)
    fy = min(max((y - y0) / res, 0.0), ny - 1.0)
    fz = min(max((z - z0) / dz, 0.0), nz - 1.0)
    ix = min(int(fx), nx - 2)
    iy = min(int(fy), ny - 2)
    iz = min(int(fz), nz - 2)
    wx = fx - ix
    wy = fy - iy
    wz = fz - iz
    i = (iz * ny + iy) * nx + ix
    j = i + ny * nx
    v0 = a[i] * (1 - wx) + a[i + 1] * wx
    v1 = a[i + nx] * (1 - wx) + a[i + nx + 1] * wx
    p0 = v0 * (1 - wy) + v1 * wy
    v0 = a[j] * (1 - wx) + a[j + 1] * wx
    v1 = a[j + nx] * (1 - wx) + a[j + nx + 1] * wx
    p1 = v0 * (1 - wy) + v1 * wy
    va = p0 * (1 - wz) + p1 * wz
    v0 = b[i] * (1 - wx) + b[i + 1] * wx
    v1 = b[i + nx] * (1 - wx) + b[i + nx + 1] * wx
    p0 = v0 * (1 - wy) + v1 * wy
    v0 = b[j] * (1 - wx) + b[j + 1] * wx
    v1 = b[j + nx] * (1 - wx) + b[j + nx + 1] * wx
    p1 = v0 * (1 - wy) + v1 * wy
    return va, p0 * (1 - wz) + p1 * wz


@njit(cache=True)
def _evaluate(cfg, u, r, w, k0, k1, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
              X, Y, Z, psi_end, cost, cbf, nr, hmin):
    """Fill rows k0..k1 of X, Y, Z (n, p + 1), psi_end, cost, cbf margin, no-reversing
    margin and lowest predicted h (n,); return (h at the pose, t_c at the pose)."""
    x, y, z, psi, dt = cfg[_X], cfg[_Y], cfg[_Z], cfg[_PSI], cfg[_DT]
    p = int(cfg[_P])
    cx, cy, cz = cfg[_CX], cfg[_CY], cfg[_CZ]
    x0, y0, z0, res, dz = cfg[_X0], cfg[_Y0], cfg[_Z0], cfg[_RES], cfg[_DZ]
    t0, mts, Q, Qp, R, Rw, gamma, hw = (cfg[_T0], cfg[_MTS], cfg[_Q], cfg[_QP], cfg[_R],
                                        cfg[_RW], cfg[_GAMMA], cfg[_W])
    nz, ny, nx = h.shape
    hf = h.ravel()
    tf = T.ravel()
    n_m = m_off.shape[0]
    inflate = m_mu.shape[0] > 0
    tc0 = _trilinear(tf, 0, nz, ny, nx, x0, y0, z0, res, dz, x, y, z)
    H = np.empty(p + 1)
    tc = np.empty(p)
    cs = np.empty(p)
    sn = np.empty(p)
    r_trig = math.nan
    h0 = _trilinear(hf, 0, nz, ny, nx, x0, y0, z0, res, dz, x, y, z)
    e = res
    for k in range(k0, k1):
        uk = u[k]
        rk = r[k]
        wk = w[k]
        if not rk == r_trig:
            for i in range(p):
                psi_i = psi + rk * dt * i
                cs[i] = math.cos(psi_i)
                sn[i] = math.sin(psi_i)
            r_trig = rk
        ax = 0.0
        ay = 0.0
        az = 0.0
        X[k, 0] = x
        Y[k, 0] = y
        Z[k, 0] = z
        vz = (wk + cz) * dt
        for i in range(p):
            ax += (uk * cs[i] + cx) * dt
            ay += (uk * sn[i] + cy) * dt
            az += vz
            X[k, i + 1] = ax + x
            Y[k, i + 1] = ay + y
            Z[k, i + 1] = az + z
        for i in range(p + 1):
            xi = X[k, i]
            yi = Y[k, i]
            zi = Z[k, i]
            if i == 0:
                hv = h0
            else:
                hv, tc[i - 1] = _trilinear2(hf, tf, nz, ny, nx, x0, y0, z0, res, dz, xi, yi,
                                            zi)
            if n_m:
                t = t0 + mts * (dt * i)
                for j in range(n_m):
                    mv = _trilinear(m_h, m_off[j], m_shape[j, 0], m_shape[j, 1],
                                    m_shape[j, 2], m_origin[j, 0], m_origin[j, 1],
                                    m_origin[j, 2], m_origin[j, 3], m_origin[j, 4],
                                    xi - m_vel[j, 0] * t, yi - m_vel[j, 1] * t,
                                    zi - m_vel[j, 2] * t)
                    if inflate:
                        mj = m_mu[j, i]
                        mv = (mv - mj) / (1.0 - mj)
                    hv = min(hv, mv)
            H[i] = hv
        c = Q * _pairwise_sum(tc, 0, p - 1) + Qp * tc[p - 1] + R * (rk * rk) + Rw * (wk * wk)
        pe = psi + rk * dt * p
        psi_end[k] = pe
        if hw > 0:
            xe = X[k, p]
            ye = Y[k, p]
            ze = Z[k, p]
            gx = (_trilinear(tf, 0, nz, ny, nx, x0, y0, z0, res, dz, xe + e, ye, ze)
                  - _trilinear(tf, 0, nz, ny, nx, x0, y0, z0, res, dz, xe - e, ye, ze))
            gy = (_trilinear(tf, 0, nz, ny, nx, x0, y0, z0, res, dz, xe, ye + e, ze)
                  - _trilinear(tf, 0, nz, ny, nx, x0, y0, z0, res, dz, xe, ye - e, ze))
            norm = math.hypot(gx, gy)
            if not norm > 0:
                norm = 1.0
            cos = math.cos(pe) * (-gx / norm) + math.sin(pe) * (-gy / norm)
            c = c + hw * (1.0 - cos)
        cost[k] = c
        m = math.inf
        lo = math.inf
        for i in range(p):
            m = min(m, H[i + 1] - (1.0 - gamma) * H[i])
            lo = min(lo, H[i + 1])
        cbf[k] = m
        hmin[k] = lo
        nr[k] = tc0 - tc[p - 1]
    # (the movers' minimum at the pose: H[0] of the last candidate, the same for all)
    if k1 > k0:
        h0 = H[0]
    return h0, tc0


@njit(cache=True)
def _candidates(box, num, num_w, u, r, w, k0):
    """The box's grid (num u and r values, num_w w values) at rows k0.. (w outermost)."""
    k = k0
    for l in range(num_w):  # noqa: E741
        wl = _linspace(box[4], box[5], num_w, l)
        for j in range(num):
            rj = _linspace(box[2], box[3], num, j)
            for i in range(num):
                u[k] = _linspace(box[0], box[1], num, i)
                r[k] = rj
                w[k] = wl
                k += 1
    return k


@njit(cache=True)
def _sampled(cfg, box, num, num_w, num_fine, num_fine_w, num_rescue, no_reversing,
             max_clearance, tol, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu, u, r, w,
             X, Y, Z, psi_end, cost, cbf, nr, hmin):
    """The coarse grid, the fine grid one coarse step around the best, and the rescue
    (the whole box at num_rescue u and r values) when nothing is feasible; returns
    (candidates used, chosen index, fallback code, iterations, h0, tc0)."""
    n = _candidates(box, num, num_w, u, r, w, 0)
    h0, tc0 = _evaluate(cfg, u, r, w, 0, n, h, T, m_h, m_off, m_shape, m_origin, m_vel,
                        m_mu, X, Y, Z, psi_end, cost, cbf, nr, hmin)
    k, fb = _choose(cost, cbf, nr, hmin, n, no_reversing, max_clearance, tol)
    du = (box[1] - box[0]) / (num - 1)
    dr = (box[3] - box[2]) / (num - 1)
    dw = (box[5] - box[4]) / (num_w - 1) if num_w > 1 else 0.0
    if not (du > 0 or dr > 0 or dw > 0):
        return n, k, fb, 1, h0, tc0
    fine = np.empty(6)
    fine[0] = max(box[0], u[k] - du)
    fine[1] = min(box[1], u[k] + du)
    fine[2] = max(box[2], r[k] - dr)
    fine[3] = min(box[3], r[k] + dr)
    fine[4] = max(box[4], w[k] - dw)
    fine[5] = min(box[5], w[k] + dw)
    m = _candidates(fine, num_fine, num_fine_w, u, r, w, n)
    _evaluate(cfg, u, r, w, n, m, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
              X, Y, Z, psi_end, cost, cbf, nr, hmin)
    k, fb = _choose(cost, cbf, nr, hmin, m, no_reversing, max_clearance, tol)
    if fb == 0 or num_rescue == 0:
        return m, k, fb, 2, h0, tc0
    n3 = _candidates(box, num_rescue, num_w, u, r, w, m)
    _evaluate(cfg, u, r, w, m, n3, h, T, m_h, m_off, m_shape, m_origin, m_vel, m_mu,
              X, Y, Z, psi_end, cost, cbf, nr, hmin)
    k, fb = _choose(cost, cbf, nr, hmin, n3, no_reversing, max_clearance, tol)
    return n3, k, fb, 3, h0, tc0


_NO_MOVERS = (np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3), np.int64),
              np.zeros((0, 5)), np.zeros((0, 3)))
_NO_INFLATION = np.zeros((0, 0))


def pack_movers(movers: list) -> tuple[np.ndarray, ...]:
    """The movers' 3D fields (barrier3d.MovingTerm3D) as (flat h, offsets, shapes (k, 3),
    origins (x0, y0, z0, res, dz), velocities (k, 3)) for the kernel."""
    if not movers:
        return _NO_MOVERS
    sizes = [m.h0.size for m in movers]
    flat = np.concatenate([np.ascontiguousarray(m.h0, float).ravel() for m in movers])
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    shape = np.array([m.grid.shape for m in movers], np.int64)
    origin = np.array([(m.grid.x0, m.grid.y0, m.grid.z0, m.grid.res, m.grid.dz)
                       for m in movers], float)
    vel = np.array([m.velocity for m in movers], float)
    return flat, off, shape, origin, vel


def config(x: float, y: float, z: float, psi: float, *, dt: float, horizon: int, grid,
           t0: float, mover_time_scale: float, Q: float, Qp: float, R: float, Rw: float,
           gamma: float, heading_weight: float,
           current: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The kernel's scalar inputs as one array."""
    return np.array([x, y, z, psi, dt, horizon, *current, grid.x0, grid.y0, grid.z0,
                     grid.res, grid.dz, t0, mover_time_scale, Q, Qp, R, Rw, gamma,
                     heading_weight], float)


def at_pose(cfg: np.ndarray, x: float, y: float, z: float, psi: float, t0: float,
            current: tuple[float, float, float]) -> np.ndarray:
    """A copy of `cfg` at another pose, time and current."""
    out = cfg.copy()
    out[_X], out[_Y], out[_Z], out[_PSI], out[_T0] = x, y, z, psi, t0
    out[_CX], out[_CY], out[_CZ] = current
    return out


def _margins(mu: np.ndarray | None) -> np.ndarray:
    return _NO_INFLATION if mu is None else np.ascontiguousarray(mu, float)


def evaluate(cfg: np.ndarray, u, r, w, h: np.ndarray, T: np.ndarray, movers: tuple,
             mu: np.ndarray | None = None) -> tuple:
    """Roll out and score candidates (u, r, w); returns (X, Y, Z, psi_end, cost,
    cbf_margin, nr_margin, h_min, h0, tc0)."""
    u, r, w = (np.ascontiguousarray(a, float) for a in (u, r, w))
    n, p1 = u.shape[0], int(cfg[_P]) + 1
    XYZ, vec = np.empty((3, n, p1)), np.empty((5, n))
    h0, tc0 = _evaluate(cfg, u, r, w, 0, n, np.ascontiguousarray(h, float),
                        np.ascontiguousarray(T, float), *movers, _margins(mu), *XYZ, *vec)
    return (*XYZ, *vec, h0, tc0)


def sampled(cfg: np.ndarray, box, num: int, num_w: int, num_fine: int, num_fine_w: int,
            num_rescue: int, no_reversing: bool, tol: float, h: np.ndarray, T: np.ndarray,
            movers: tuple, mu: np.ndarray | None = None, max_clearance: bool = True
            ) -> tuple:
    """The whole sampled search; returns (u, r, w, X, Y, Z, psi_end, cost, cbf_margin,
    nr_margin, h_min, h0, tc0, k, fallback, iterations) over the candidates used."""
    n = (num * num * num_w + num_fine * num_fine * num_fine_w
         + num_rescue * num_rescue * num_w)
    p1 = int(cfg[_P]) + 1
    vec, XYZ = np.empty((8, n)), np.empty((3, n, p1))
    m, k, fb, iters, h0, tc0 = _sampled(
        cfg, np.asarray(box, float), num, num_w, num_fine, num_fine_w, num_rescue,
        no_reversing, max_clearance, tol, np.ascontiguousarray(h, float),
        np.ascontiguousarray(T, float), *movers, _margins(mu), vec[0], vec[1], vec[2],
        XYZ[0], XYZ[1], XYZ[2], *vec[3:])
    (u, r, w, psi_end, cost, cbf, nr, hmin), (X, Y, Z) = vec[:, :m], XYZ[:, :m]
    return u, r, w, X, Y, Z, psi_end, cost, cbf, nr, hmin, h0, tc0, k, FALLBACKS[fb], iters


def warm_up() -> None:
    """Compile (or load from numba's cache) a 3D world's kernels: a tiny 3D run with
    two scans, so the search, the seabed's distance, the 3D sonar and the incremental
    fields' kernels (eager and lazy T_C) are ready before the first real step."""
    from types import SimpleNamespace as NS

    from planner.fields.incremental3d import IncrementalArrival3D, IncrementalBarrier3D
    from planner.world.geometry3d import build_geometry3d, rasterise3d
    from planner.world.grid3d import Grid3D
    from planner.world.seabed import build_seabed

    g = Grid3D.for_map(8.0, 8.0, 1.0, -4.0, 0.0, 1.0)
    seabed = build_seabed(NS(kind="flat", z=-3.0), 8.0, 8.0, -4.0, 0.0)
    raster = rasterise3d(build_geometry3d([], seabed, 0.0), g)
    seabed.signed_distance(np.array([4.0]), np.array([4.0]), np.array([-1.0]))
    from planner.sensing.sonar3d import Sonar3D

    sonar = Sonar3D(raster, [], "local", 3.0)
    h = IncrementalBarrier3D(g)
    eager = IncrementalArrival3D(g, (6.0, 6.0, -1.5))
    lazy = IncrementalArrival3D(g, (6.0, 6.0, -1.5), lazy=True)
    for x in (2.0, 5.0):
        sonar.scan(x, 2.0, -1.5, x, force=True)
        b = h.update(sonar.known.occ, raster.sd)
        t = eager.update(sonar.known.occ)
        lazy.update(sonar.known.occ, at=(x, 2.0, -1.5, 0.5))
        lazy.ensure(x + 1.0, 3.0, -1.5, 0.5)
    cfg = config(2.0, 2.0, -1.5, 0.0, dt=0.1, horizon=3, grid=g, t0=0.0,
                 mover_time_scale=1.0, Q=1.0, Qp=1.0, R=0.1, Rw=0.1, gamma=0.1,
                 heading_weight=1.0)
    sampled(cfg, (0.0, 1.0, -0.1, 0.1, -0.1, 0.1), 3, 3, 3, 3, 3, True, 1e-9, b.h, t.T,
            _NO_MOVERS)
