"""Re-marching the signed distance d of a 3D grid after nodes become blocked (numba,
`cache=True`): `_distance_kernel.remarch` with a third axis and a spacing per axis.

The same march as the 2D kernel (which says why it equals scikit-fmm's narrow-band
distance march, distance_marcher.cpp, at the nodes it re-marches): the nodes no farther
from a new node than their old |d| (capped at the band) plus `slack` cells are marched
again with scikit-fmm's arithmetic (per axis its own dx: the crossing `dx phi / (phi -
phi')` beside a sign change, the quadratic's terms weighted by 1 / dx^2, axes in array
order z, y, x as scikit-fmm loops them), in its order, the kept nodes around them taking
part with their stored values. The arrays are flat (nz * ny * nx, C order).

The re-marched set's lower bound on the distance to the new nodes is the 2D kernel's,
per block of BLOCK^3 nodes (`block_bounds`: the least over the blocks holding a new
node of the per-axis gaps' hypot, by a separable minimum).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.fields._distance_kernel import _clip, _pop, _set
from planner.fields._heap import push as _push

_KEPT, _FAR, _NARROW, _FROZEN, _EVENT = 0, 1, 2, 3, 4  # node states in one re-march
BLOCK = 4  # nodes per block side of the set's lower bound


@njit(cache=True, inline="always")
def _nb(k, iz, iy, ix, axis, j, nz, ny, nx):
    """The node j (-2..2) steps from k = (iz, iy, ix) along axis 0 (z), 1 (y), 2 (x), or
    -1 beyond the grid."""
    if axis == 0:
        t = iz + j
        return k + j * ny * nx if 0 <= t < nz else -1
    if axis == 1:
        t = iy + j
        return k + j * nx if 0 <= t < ny else -1
    t = ix + j
    return k + j if 0 <= t < nx else -1


@njit(cache=True, inline="always")
def _coords(k, ny, nx):
    s = ny * nx
    iz = k // s
    r = k - iz * s
    iy = r // nx
    return iz, iy, r - iy * nx


@njit(cache=True, nogil=True)
def _update(d, phi, st, k, iz, iy, ix, nz, ny, nx, idx2):
    """scikit-fmm's updatePointOrderTwo at k from the frozen nodes, idx2[axis] =
    1 / dx^2 (first order when the second-order quadratic has no root, the first-order
    minimum when neither has)."""
    a = 0.0
    b = 0.0
    c = 0.0
    a1 = 0.0
    b1 = 0.0
    c1 = 0.0
    for axis in range(3):
        w = idx2[axis]
        v1 = math.inf
        v2 = math.inf
        for j in (-1, 1):
            m = _nb(k, iz, iy, ix, axis, j, nz, ny, nx)
            if m != -1 and st[m] == _FROZEN and abs(d[m]) < abs(v1):
                v1 = d[m]
                m2 = _nb(k, iz, iy, ix, axis, 2 * j, nz, ny, nx)
                if m2 != -1 and st[m2] == _FROZEN and (
                        (d[m2] <= v1 and v1 >= 0) or (d[m2] >= v1 and v1 <= 0)):
                    v2 = d[m2]
        if v1 < math.inf:
            a1 += w
            b1 -= w * 2 * v1
            c1 += w * (v1 * v1)
        if v2 < math.inf:
            tp = (1.0 / 3.0) * (4 * v1 - v2)
            a += w * 2.25
            b -= w * 2 * 2.25 * tp
            c += w * 2.25 * (tp * tp)
        elif v1 < math.inf:
            a += w
            b -= w * 2 * v1
            c += w * (v1 * v1)
    up = phi[k] > 2.220446049250313e-16
    c -= 1
    det = b * b - 4 * a * c
    if det >= 0:
        return ((-b + math.sqrt(det)) if up else (-b - math.sqrt(det))) / 2.0 / a
    c1 -= 1
    det = b1 * b1 - 4 * a1 * c1
    if det >= 0:
        return ((-b1 + math.sqrt(det)) if up else (-b1 - math.sqrt(det))) / 2.0 / a1
    return -b1 / (2.0 * a1)


@njit(cache=True, nogil=True)
def _crossing(phi, k, iz, iy, ix, nz, ny, nx, dx):
    """scikit-fmm's initial distance of k when it borders a sign change of phi, or 0."""
    dsum = 0.0
    borders = False
    for axis in range(3):
        ld = 0.0
        for j in (-1, 1):
            m = _nb(k, iz, iy, ix, axis, j, nz, ny, nx)
            if m != -1 and phi[k] * phi[m] < 0:
                borders = True
                dd = dx[axis] * phi[k] / (phi[k] - phi[m])
                if ld == 0 or ld > dd:
                    ld = dd
        if ld > 0:
            dsum += 1 / ld / ld
    if not borders:
        return 0.0
    if phi[k] < 0:
        return -math.sqrt(1 / dsum)
    return math.sqrt(1 / dsum)


@njit(cache=True, nogil=True)
def _gap(delta, sp):
    """The least distance (m) along one axis between nodes of two blocks `delta` blocks
    apart: (|delta| - 1) BLOCK + 1 cells (0 in the same block)."""
    a = abs(delta)
    if a == 0:
        return 0.0
    return ((a - 1) * BLOCK + 1) * sp


@njit(cache=True, nogil=True)
def block_bounds(new, nz, ny, nx, dz, res, box):
    """Per block of the region `box` (bz0, bz1, by0, by1, bx0, bx1, in blocks) a lower
    bound (m) of the distance from its nodes to the nodes `new` (flat): the least over
    the blocks holding a new node of the per-axis gaps' hypot (the 2D kernel's bound),
    by three passes of a separable minimum (along x, then y, then z); flat, C order."""
    bz0, bz1, by0, by1, bx0, bx1 = box[0], box[1], box[2], box[3], box[4], box[5]
    gz, gy, gx = bz1 - bz0 + 1, by1 - by0 + 1, bx1 - bx0 + 1
    n = gz * gy * gx
    mark = np.zeros(n, np.bool_)
    s = ny * nx
    for k in new:
        iz = k // s
        r = k - iz * s
        iy = r // nx
        ix = r - iy * nx
        mark[((iz // BLOCK - bz0) * gy + iy // BLOCK - by0) * gx + ix // BLOCK - bx0] = True
    inf = math.inf
    a = np.full(n, inf)
    for z in range(gz):  # along x: the squared gap to the nearest marked block of the row
        for y in range(gy):
            row = (z * gy + y) * gx
            for x in range(gx):
                if mark[row + x]:
                    for t in range(gx):
                        g = _gap(t - x, res)
                        if g * g < a[row + t]:
                            a[row + t] = g * g
    b = np.full(n, inf)
    for z in range(gz):  # along y
        for x in range(gx):
            for y in range(gy):
                v = a[(z * gy + y) * gx + x]
                if v == inf:
                    continue
                for t in range(gy):
                    g = _gap(t - y, res)
                    i = (z * gy + t) * gx + x
                    if v + g * g < b[i]:
                        b[i] = v + g * g
    c = np.full(n, inf)
    for y in range(gy):  # along z
        for x in range(gx):
            for z in range(gz):
                v = b[(z * gy + y) * gx + x]
                if v == inf:
                    continue
                for t in range(gz):
                    g = _gap(t - z, dz)
                    i = (t * gy + y) * gx + x
                    if v + g * g < c[i]:
                        c[i] = v + g * g
    for i in range(n):
        c[i] = math.sqrt(c[i])
    return c


@njit(cache=True, nogil=True)
def remarch(d, phi, st, pos, nz, ny, nx, dx, band, new, slack, h, low, box):
    """Re-march d where it can change after the nodes `new` (flat) became blocked; `dx`
    (3,) the spacing per axis (z, y, x), `low` the per-block bounds over the block region
    `box` (block_bounds); `st` (int8) and `pos` (int64) work arrays of the grid's size,
    `st` all zero on entry and return. Returns the number of re-marched nodes, or -1 (d
    untouched) when the heap overflows. `h`, when not empty, gets clip(d / band) at the
    re-marched nodes."""
    bz0, bz1, by0, by1, bx0, bx1 = box[0], box[1], box[2], box[3], box[4], box[5]
    gw = bx1 - bx0 + 1
    gh = by1 - by0 + 1
    sl = slack * max(dx[0], dx[1])
    z0, z1 = bz0 * BLOCK, min(bz1 * BLOCK + BLOCK - 1, nz - 1)
    y0, y1 = by0 * BLOCK, min(by1 * BLOCK + BLOCK - 1, ny - 1)
    x0, x1 = bx0 * BLOCK, min(bx1 * BLOCK + BLOCK - 1, nx - 1)
    s = ny * nx
    nre = 0
    for iz in range(z0, z1 + 1):
        for iy in range(y0, y1 + 1):
            row = ((iz // BLOCK - bz0) * gh + iy // BLOCK - by0) * gw - bx0
            for ix in range(x0, x1 + 1):
                k = iz * s + iy * nx + ix
                if low[row + ix // BLOCK] <= min(abs(d[k]), band) + sl:
                    st[k] = _FAR
                    nre += 1
    re = np.empty(nre, np.int64)
    old = np.empty(nre, np.float64)
    i = 0
    for iz in range(z0, z1 + 1):
        for iy in range(y0, y1 + 1):
            for ix in range(x0, x1 + 1):
                k = iz * s + iy * nx + ix
                if st[k] == _FAR:
                    re[i] = k
                    old[i] = d[k]
                    i += 1
                    v = _crossing(phi, k, iz, iy, ix, nz, ny, nx, dx)
                    if v != 0.0:
                        d[k] = v
                        st[k] = _FROZEN
    ring = np.empty(12 * nre + 1, np.int64)
    nring = 0
    cap = 13 * nre + 64  # every node at most once: the set and its ring (<= 12 per node)
    hk = np.empty(cap, np.float64)
    hp = np.empty(cap, np.int64)
    hn = 0
    for i in range(nre):
        k = re[i]
        iz, iy, ix = _coords(k, ny, nx)
        for axis in range(3):
            for j in (-2, -1, 1, 2):
                m = _nb(k, iz, iy, ix, axis, j, nz, ny, nx)
                if m == -1 or st[m] != _KEPT:
                    continue
                mz, my, mx = iz, iy, ix
                if axis == 0:
                    mz += j
                elif axis == 1:
                    my += j
                else:
                    mx += j
                if _crossing(phi, m, mz, my, mx, nz, ny, nx, dx) != 0.0:
                    st[m] = _FROZEN
                elif abs(d[m]) <= band:
                    st[m] = _EVENT
                    hn = _push(hk, hp, pos, hn, abs(d[m]), m)
                else:
                    continue
                ring[nring] = m
                nring += 1
    idx2 = np.empty(3)
    for a in range(3):
        idx2[a] = 1.0 / dx[a] / dx[a]
    for i in range(nre):  # scikit-fmm's initalizeNarrow: far nodes beside a frozen node
        k = re[i]
        if st[k] != _FAR:
            continue
        iz, iy, ix = _coords(k, ny, nx)
        near = False
        for axis in range(3):
            for j in (-1, 1):
                m = _nb(k, iz, iy, ix, axis, j, nz, ny, nx)
                if m != -1 and st[m] == _FROZEN:
                    near = True
        if near:
            v = _update(d, phi, st, k, iz, iy, ix, nz, ny, nx, idx2)
            d[k] = v
            st[k] = _NARROW
            hn = _push(hk, hp, pos, hn, abs(v), k)
    batch = np.empty(16, np.int64)
    ok = hn >= 0
    while ok and hn > 0:
        key, k, hn = _pop(hk, hp, pos, hn)
        if key > band:
            break
        nb = 0
        st[k] = _FROZEN
        batch[nb] = k
        nb += 1
        while hn > 0 and hk[0] == key:  # equal keys freeze together
            key2, k2, hn = _pop(hk, hp, pos, hn)
            st[k2] = _FROZEN
            if nb == batch.size:
                grown = np.empty(2 * nb, np.int64)
                grown[:nb] = batch
                batch = grown
            batch[nb] = k2
            nb += 1
        for bi in range(nb):
            a = batch[bi]
            az, ay, ax = _coords(a, ny, nx)
            for axis in range(3):
                for j in (-1, 1):
                    m = _nb(a, az, ay, ax, axis, j, nz, ny, nx)
                    if m == -1:
                        continue
                    mz, my, mx = az, ay, ax
                    if axis == 0:
                        mz += j
                    elif axis == 1:
                        my += j
                    else:
                        mx += j
                    sm = st[m]
                    if sm == _NARROW or sm == _FAR:
                        v = _update(d, phi, st, m, mz, my, mx, nz, ny, nx, idx2)
                        if v != 0.0:
                            d[m] = v
                            if sm == _NARROW:
                                _set(hk, hp, pos, hn, abs(v), m)
                            else:
                                st[m] = _NARROW
                                hn = _push(hk, hp, pos, hn, abs(v), m)
                                if hn < 0:
                                    ok = False
                                    break
                    elif sm == _FROZEN:  # the far node over a frozen one
                        m2 = _nb(a, az, ay, ax, axis, 2 * j, nz, ny, nx)
                        if m2 != -1 and st[m2] == _NARROW:
                            mz, my, mx = az, ay, ax
                            if axis == 0:
                                mz += 2 * j
                            elif axis == 1:
                                my += 2 * j
                            else:
                                mx += 2 * j
                            v = _update(d, phi, st, m2, mz, my, mx, nz, ny, nx, idx2)
                            if v != 0.0:
                                d[m2] = v
                                _set(hk, hp, pos, hn, abs(v), m2)
                if not ok:
                    break
            if not ok:
                break
    if not ok:  # heap overflow: restore d
        for i in range(nre):
            d[re[i]] = old[i]
    else:
        for i in range(nre):
            k = re[i]
            if st[k] != _FROZEN:
                d[k] = band if phi[k] > 0 else -band
            if h.size:
                h[k] = _clip(d[k] / band)
    for i in range(nre):
        st[re[i]] = _KEPT
    for i in range(nring):
        st[ring[i]] = _KEPT
    return nre if ok else -1
