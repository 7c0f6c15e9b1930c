"""The exact distance from points to the seabed surface (numba, `cache=True`).

The seabed is a triangulated height lattice (planner/world/seabed.py): heights Z[j, i] at
(ox + i c, oy + j c), each cell split along its diagonal from (i, j) to (i + 1, j + 1)
into the triangles (00, 10, 11) (where the local x fraction >= the y fraction) and
(00, 11, 01), the lattice clamped at its edge (seabed.py pads it so the map and a margin
lie inside). A point's distance is the least over the triangles of the exact
point-triangle distance (Ericson, Real-Time Collision Detection, 5.1.5), searched only
where it can beat the vertical gap (an upper bound: the point straight below or above
is on the surface) or the last point's distance plus the step from it: blocks of BLOCK x
BLOCK cells are skipped when their horizontal
distance and height range put them farther, then cells likewise. Negative below the
surface (inside the seabed).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

BLOCK = 8  # cells per block side of the search's first pruning


@njit(cache=True, inline="always")
def height_at(Z, ox, oy, c, x, y):
    """The lattice surface's height at (x, y), clamped at the lattice's edge."""
    ny, nx = Z.shape
    fx = min(max((x - ox) / c, 0.0), nx - 1.0)
    fy = min(max((y - oy) / c, 0.0), ny - 1.0)
    ix = min(int(fx), nx - 2)
    iy = min(int(fy), ny - 2)
    ax = fx - ix
    ay = fy - iy
    z00 = Z[iy, ix]
    if ax >= ay:
        return z00 + (Z[iy, ix + 1] - z00) * ax + (Z[iy + 1, ix + 1] - Z[iy, ix + 1]) * ay
    return z00 + (Z[iy + 1, ix + 1] - Z[iy + 1, ix]) * ax + (Z[iy + 1, ix] - z00) * ay


@njit(cache=True)
def heights(Z, ox, oy, c, x, y):
    """height_at for arrays of points (flat)."""
    out = np.empty(x.size)
    for k in range(x.size):
        out[k] = height_at(Z, ox, oy, c, x[k], y[k])
    return out


@njit(cache=True, inline="always")
def _dot(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(cache=True)
def _tri2(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Squared distance from p to the triangle abc (Ericson's closest point)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = _dot(abx, aby, abz, apx, apy, apz)
    d2 = _dot(acx, acy, acz, apx, apy, apz)
    if d1 <= 0 and d2 <= 0:
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = _dot(abx, aby, abz, bpx, bpy, bpz)
        d4 = _dot(acx, acy, acz, bpx, bpy, bpz)
        vc = d1 * d4 - d3 * d2
        cpx, cpy, cpz = px - cx, py - cy, pz - cz
        d5 = _dot(abx, aby, abz, cpx, cpy, cpz)
        d6 = _dot(acx, acy, acz, cpx, cpy, cpz)
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0 and d4 <= d3:
            qx, qy, qz = bx, by, bz
        elif vc <= 0 and d1 >= 0 and d3 <= 0:
            v = d1 / (d1 - d3)
            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        elif d6 >= 0 and d5 <= d6:
            qx, qy, qz = cx, cy, cz
        elif vb <= 0 and d2 >= 0 and d6 <= 0:
            w = d2 / (d2 - d6)
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            qx, qy, qz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        else:
            den = 1.0 / (va + vb + vc)
            v = vb * den
            w = vc * den
            qx = ax + abx * v + acx * w
            qy = ay + aby * v + acy * w
            qz = az + abz * v + acz * w
    dx, dy, dz = px - qx, py - qy, pz - qz
    return dx * dx + dy * dy + dz * dz


@njit(cache=True)
def _point(Z, ox, oy, c, bmin, bmax, px, py, pz, bound):
    """The signed distance at p; `bound` an upper bound of the unsigned one (inf: none)."""
    ny, nx = Z.shape
    f = height_at(Z, ox, oy, c, px, py)
    gap = pz - f
    best2 = min(gap * gap, bound * bound)
    if best2 == 0.0:
        return 0.0
    best = math.sqrt(best2)
    nby, nbx = bmin.shape
    span = BLOCK * c
    bx0 = max(int(math.floor((px - best - ox) / span)), 0)
    bx1 = min(int(math.floor((px + best - ox) / span)), nbx - 1)
    by0 = max(int(math.floor((py - best - oy) / span)), 0)
    by1 = min(int(math.floor((py + best - oy) / span)), nby - 1)
    for by in range(by0, by1 + 1):
        ylo = oy + by * span
        hy = max(ylo - py, 0.0, py - (ylo + span))
        for bx in range(bx0, bx1 + 1):
            xlo = ox + bx * span
            hx = max(xlo - px, 0.0, px - (xlo + span))
            vd = max(bmin[by, bx] - pz, 0.0, pz - bmax[by, bx])
            if hx * hx + hy * hy + vd * vd >= best2:
                continue
            for iy in range(by * BLOCK, min(by * BLOCK + BLOCK, ny - 1)):
                y0 = oy + iy * c
                cy = max(y0 - py, 0.0, py - (y0 + c))
                for ix in range(bx * BLOCK, min(bx * BLOCK + BLOCK, nx - 1)):
                    x0 = ox + ix * c
                    cx = max(x0 - px, 0.0, px - (x0 + c))
                    z00 = Z[iy, ix]
                    z10 = Z[iy, ix + 1]
                    z01 = Z[iy + 1, ix]
                    z11 = Z[iy + 1, ix + 1]
                    lo = min(min(z00, z10), min(z01, z11))
                    hi = max(max(z00, z10), max(z01, z11))
                    cv = max(lo - pz, 0.0, pz - hi)
                    if cx * cx + cy * cy + cv * cv >= best2:
                        continue
                    x1 = x0 + c
                    y1 = y0 + c
                    d2 = _tri2(px, py, pz, x0, y0, z00, x1, y0, z10, x1, y1, z11)
                    if d2 < best2:
                        best2 = d2
                    d2 = _tri2(px, py, pz, x0, y0, z00, x1, y1, z11, x0, y1, z01)
                    if d2 < best2:
                        best2 = d2
    d = math.sqrt(best2)
    return -d if gap < 0 else d


@njit(cache=True)
def signed_distances(Z, ox, oy, c, bmin, bmax, x, y, z, prev):
    """The signed distance (m) from each point (flat arrays) to the surface. Each point's
    search is bounded by its predecessor's distance plus the step between them (the
    distance is 1-Lipschitz), the first's by `prev` (x, y, z, its distance; a distance
    of inf: none), which is left at the last point."""
    out = np.empty(x.size)
    px, py, pz, pd = prev[0], prev[1], prev[2], prev[3]
    for k in range(x.size):
        dx, dy, dz = x[k] - px, y[k] - py, z[k] - pz
        bound = abs(pd) + math.sqrt(dx * dx + dy * dy + dz * dz)
        pd = _point(Z, ox, oy, c, bmin, bmax, x[k], y[k], z[k], bound)
        out[k] = pd
        px, py, pz = x[k], y[k], z[k]
    prev[0], prev[1], prev[2], prev[3] = px, py, pz, pd
    return out


def block_ranges(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per block of BLOCK x BLOCK cells the least and largest height of its nodes."""
    ny, nx = Z.shape
    nby, nbx = -(-(ny - 1) // BLOCK), -(-(nx - 1) // BLOCK)
    lo = np.empty((nby, nbx))
    hi = np.empty((nby, nbx))
    for by in range(nby):
        rows = Z[by * BLOCK:min(by * BLOCK + BLOCK, ny - 1) + 1]
        for bx in range(nbx):
            part = rows[:, bx * BLOCK:min(bx * BLOCK + BLOCK, nx - 1) + 1]
            lo[by, bx] = part.min()
            hi[by, bx] = part.max()
    return lo, hi
