"""The simulator's substeps of one planner step compiled (numba, `cache=True`, no
fastmath): the PI velocity tracker, the semi-implicit Euler dynamics and the drift with
a uniform or vortex current, in the same floating-point order as
`vehicle.VelocityTracker.__call__`, `vehicle.integrate` and `currents.Uniform` /
`currents.Vortex.velocity` (+ - * / are IEEE-exact in both, cos and sin are libm's), so
every pose is the same to the bit (tests/planner/vehicle/test_vehicle_kernel.py). Imported on first
use by planner/sim/simulation.py; the goal check and the path length stay in Python (`math.hypot`
is not libm's `hypot`), the kernel only stops early where the goal may be near.

Arrays (float64): `state` [x, y, psi, u, r, iu, ir] (m, m, rad, m/s, rad/s and the
tracker's two integrals), updated in place; `plant` (`pack_plant`) the
simulated model; `tracker` (`pack_tracker`) the tracker's gains, its model's damping
and the thrust limits; `current` [kind, a, b, c, d] (`pack_current`); `goal` [gx, gy,
r2], r2 a squared radius no smaller than the goal tolerance's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

STILL, UNIFORM, VORTEX = 0.0, 1.0, 2.0


def substeps(state, u_ref, r_ref, n, plant, tracker, dt, current, goal, t, xy, times, k0):
    """Up to n substeps of dt s from `state` at time t toward the reference (u_ref,
    r_ref); the start goes to xy[k0], times[k0], the poses and times after each substep
    to xy[k0 + 1 + i], times[k0 + 1 + i]. Stops after the first substep that ends within
    sqrt(goal[2]) of the goal. Returns the number of substeps taken."""
    m_u = plant[0] + plant[2]  # m + Xu_dot, as in vehicle.integrate
    m_r = plant[1] + plant[3]  # Iz + Nr_dot
    p_xu, p_xuu, p_nr, p_nrr = plant[4], plant[5], plant[6], plant[7]
    kp_u, ki_u, kp_r, ki_r = tracker[0], tracker[1], tracker[2], tracker[3]
    t_xu, t_xuu, t_nr, t_nrr = tracker[4], tracker[5], tracker[6], tracker[7]
    fx_min, fx_max, tz_max = tracker[8], tracker[9], tracker[10]
    kind = current[0]
    x, y, psi, u, r = state[0], state[1], state[2], state[3], state[4]
    iu, ir = state[5], state[6]
    gx, gy, r2 = goal[0], goal[1], goal[2]
    xy[k0, 0] = x
    xy[k0, 1] = y
    times[k0] = t
    done = 0
    for i in range(n):
        eu = u_ref - u
        er = r_ref - r
        fx = (t_xu + t_xuu * abs(u_ref)) * u_ref + kp_u * eu + ki_u * iu
        tz = (t_nr + t_nrr * abs(r_ref)) * r_ref + kp_r * er + ki_r * ir
        fx_c = min(max(fx, fx_min), fx_max)
        tz_c = min(max(tz, -tz_max), tz_max)
        if fx_c == fx:  # anti-windup, as VelocityTracker
            iu += eu * dt
        if tz_c == tz:
            ir += er * dt
        u_n = u + dt * (fx_c - (p_xu + p_xuu * abs(u)) * u) / m_u
        r_n = r + dt * (tz_c - (p_nr + p_nrr * abs(r)) * r) / m_r
        x_n = x + u_n * math.cos(psi) * dt
        y_n = y + u_n * math.sin(psi) * dt
        if kind == UNIFORM:
            x_n = x_n + current[1] * dt
            y_n = y_n + current[2] * dt
        elif kind == VORTEX:  # currents.Vortex.velocity at the substep's start
            dx = x - current[1]
            dy = y - current[2]
            k = current[3] / max(dx * dx + dy * dy, current[4])
            x_n = x_n + -k * dy * dt
            y_n = y_n + k * dx * dt
        psi = psi + r_n * dt
        x, y, u, r = x_n, y_n, u_n, r_n
        t = t + dt
        xy[k0 + 1 + i, 0] = x
        xy[k0 + 1 + i, 1] = y
        times[k0 + 1 + i] = t
        done = i + 1
        if (x - gx) * (x - gx) + (y - gy) * (y - gy) <= r2:
            break
    state[0], state[1], state[2], state[3], state[4] = x, y, psi, u, r
    state[5], state[6] = iu, ir
    return done


substeps = njit(cache=True)(substeps)


def pack_plant(dyn) -> np.ndarray:
    """A `vehicle.Dynamics` as the kernel's `plant`."""
    return np.array([dyn.m, dyn.Iz, dyn.Xu_dot, dyn.Nr_dot, dyn.Xu, dyn.Xuu, dyn.Nr,
                     dyn.Nrr], float)


def pack_tracker(tr) -> np.ndarray:
    """A `vehicle.VelocityTracker` (gains, its model's damping, thrust limits) as the
    kernel's `tracker` (its integrals travel separately)."""
    d = tr.dyn
    return np.array([tr.kp_u, tr.ki_u, tr.kp_r, tr.ki_r, d.Xu, d.Xuu, d.Nr, d.Nrr,
                     d.fx_min, d.fx_max, d.tz_max], float)


def pack_current(current) -> np.ndarray | None:
    """The kernel's `current` for still water (None), a `Uniform` or a `Vortex`; None
    for any other kind (the caller keeps the Python substeps)."""
    from planner.world.currents import Uniform, Vortex

    if current is None:
        return np.array([STILL, 0.0, 0.0, 0.0, 0.0])
    if type(current) is Uniform:
        return np.array([UNIFORM, current.vx, current.vy, 0.0, 0.0])
    if type(current) is Vortex:  # the same two constants as Vortex.velocity computes
        return np.array([VORTEX, current.cx, current.cy,
                         current.circulation / (2 * math.pi), current.core_radius**2])
    return None


def inputs(plant, tracker, current, goal) -> tuple:
    """(`substeps`, plant, tracker, current, goal) packed for a run: `vehicle.Dynamics`
    of the plant, the `VelocityTracker`, the current (None: still water) and the
    scenario's goal, its tolerance squared with rounding slack (a superset of the goal
    disc: the caller decides with `math.hypot`); () when the current is not one the
    kernel models (a sampled current keeps the Python substeps)."""
    packed = pack_current(current)
    if packed is None:
        return ()
    r2 = (goal.tolerance * (1 + 1e-9) + 1e-12) ** 2
    return (substeps, pack_plant(plant), pack_tracker(tracker), packed,
            np.array([goal.x, goal.y, r2]))


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel on one substep."""
    from planner.vehicle.dynamics import Dynamics, VelocityTracker

    substeps(np.zeros(7), 0.1, 0.0, 1, pack_plant(Dynamics()),
             pack_tracker(VelocityTracker(Dynamics())), 0.01, pack_current(None),
             np.array([1.0, 1.0, 0.0]), 0.0, np.zeros((2, 2)), np.zeros(2), 0)
