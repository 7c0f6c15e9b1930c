"""The exact max(d) of a growing 3D obstacle map (numba, `cache=True`): `_max_kernel`'s
bounds and checks (that module says why they are exact) with a third axis and a spacing
per axis; `build` (the max-heap on the bounds) is the 2D kernel's, which is flat.
Distances are sqrt((dz dz_)^2 + (dy res)^2 + (dx res)^2), summed in that order."""

from __future__ import annotations

import math

from numba import njit

from planner.fields._heap import sift_down


@njit(cache=True, nogil=True)
def lower_max(ub, seen, hk, hp, pos, lag_z, lag_y, lag_x, lag_n, ny, nx, dz, res, lower,
              budget):
    """The exact max(d) and a node attaining it, or (lower, -1) when no node exceeds
    `lower`; (-1.0, -1) when the checks would scan more than `budget` lag nodes."""
    n = ub.size
    s = ny * nx
    work = 0
    best_at = -1
    while True:
        k = hp[0]
        u = -hk[0]
        if u <= lower:
            return lower, best_at
        first = seen[k]
        kz = k // s
        r = k - kz * s
        ky = r // nx
        kx = r - ky * nx
        near = math.inf
        cut = lower * lower * (1 + 1e-12)
        stop = False
        for j in range(lag_n - 1, first - 1, -1):
            ddz = (kz - lag_z[j]) * dz
            ddy = (ky - lag_y[j]) * res
            ddx = (kx - lag_x[j]) * res
            q = ddz * ddz + ddy * ddy + ddx * ddx
            if q < near:
                near = q
                if q <= cut and math.sqrt(q) <= lower:
                    work += lag_n - j
                    stop = True
                    break
        e = min(u, math.sqrt(near))
        if not stop:
            work += lag_n - first
            seen[k] = lag_n
            if e >= u:
                return u, k
            lower, best_at = e, k
        if work > budget:
            return -1.0, -1
        ub[k] = e
        sift_down(hk, hp, pos, n, 0, -e, k)


@njit(cache=True, nogil=True)
def nearest(top_at, ny, nx, dz, res, new):
    """The distance (m) from node `top_at` to the nearest of the nodes `new` (flat)."""
    s = ny * nx
    pz = top_at // s
    r = top_at - pz * s
    py = r // nx
    px = r - py * nx
    best = math.inf
    for i in range(new.size):
        iz = new[i] // s
        rr = new[i] - iz * s
        iy = rr // nx
        ddz = (iz - pz) * dz
        ddy = (iy - py) * res
        ddx = (rr - iy * nx - px) * res
        q = ddz * ddz + ddy * ddy + ddx * ddx
        if q < best:
            best = q
    return math.sqrt(best)
