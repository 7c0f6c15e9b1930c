"""Re-marching the signed distance d after nodes become blocked (numba, `cache=True`).

scikit-fmm's narrow-band distance march (`skfmm.distance(phi, narrow=band)`, second
order), redone only at the nodes whose value can change: the nodes no farther from the
new nodes' bounding box than their old |d| (capped at the band) plus `slack` cells.
A node's value depends only on the nodes between it and its nearest zero contour, and
the contour moved only next to the new nodes, so every other node keeps its old value;
those kept nodes around the re-marched set take part in the march as scikit-fmm's would:
frozen from the start if they border the zero contour, else frozen when the march
reaches their |d| (each is an event in the heap). The re-marched nodes are initialised
and updated with scikit-fmm's arithmetic (distance_marcher.cpp, scikit-fmm 2025.6: the
nodes beside a sign change of phi from the linear crossing per axis, the others by the
quadratic over every axis with a frozen neighbour, second order where the stencil's far
node is frozen and not farther, first order when that has no root, the root's sign from
phi), in scikit-fmm's order (smallest |d| first, equal keys frozen together); the
march stops at the first |d| beyond the band, and the re-marched nodes it did not reach
read +-band.

d (flat, metres) is updated in place; `phi` is the level set after the scan; `st` a
work array of zeros (n, int8) returned clean, `pos` one of n int64 (heap positions);
`h`, when not empty, gets clip(d / band) at the re-marched nodes (np.clip's values).
Per node the kernel carries its row and column rather than dividing the flat index
again (a few per cent of its time). `new_nodes` finds a scan's new nodes and `clip_h`
computes h over the map, each in one pass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.fields._heap import push as _push
from planner.fields._heap import sift_down as _sift_down
from planner.fields._heap import sift_up as _sift_up

_KEPT, _FAR, _NARROW, _FROZEN, _EVENT = 0, 1, 2, 3, 4  # node states in one re-march


@njit(cache=True, inline="always")
def _set(hk, hp, pos, n, key, node):
    """Change the key of `node` (in the heap) to `key`."""
    i = pos[node]
    if key < hk[i]:
        _sift_up(hk, hp, pos, i, key, node)
    else:
        _sift_down(hk, hp, pos, n, i, key, node)


@njit(cache=True, inline="always")
def _pop(hk, hp, pos, n):
    """Remove the smallest entry (n > 0); returns (key, node, n - 1)."""
    key, node = hk[0], hp[0]
    n -= 1
    if n > 0:
        _sift_down(hk, hp, pos, n, 0, hk[n], hp[n])
    return key, node, n


@njit(cache=True, inline="always")
def _nb(k, iy, ix, axis, j, ny, nx):
    """The node j (-2..2) steps from k = (iy, ix) along axis 0 (y) or 1 (x), or -1."""
    if axis == 0:
        t = iy + j
        return k + j * nx if 0 <= t < ny else -1
    t = ix + j
    return k + j if 0 <= t < nx else -1


@njit(cache=True, inline="always")
def _update(d, phi, st, k, iy, ix, ny, nx, idx2):
    """scikit-fmm's updatePointOrderTwo at k = (iy, ix) from the frozen nodes (first order
    when the second-order quadratic has no root, the first-order minimum when neither
    has)."""
    a = 0.0
    b = 0.0
    c = 0.0
    a1 = 0.0
    b1 = 0.0
    c1 = 0.0
    for axis in range(2):
        v1 = math.inf
        v2 = math.inf
        for j in (-1, 1):
            m = _nb(k, iy, ix, axis, j, ny, nx)
            if m != -1 and st[m] == _FROZEN and abs(d[m]) < abs(v1):
                v1 = d[m]
                m2 = _nb(k, iy, ix, axis, 2 * j, ny, nx)
                if m2 != -1 and st[m2] == _FROZEN and (
                        (d[m2] <= v1 and v1 >= 0) or (d[m2] >= v1 and v1 <= 0)):
                    v2 = d[m2]
        if v1 < math.inf:  # the first-order terms (the order-one fallback)
            a1 += idx2
            b1 -= idx2 * 2 * v1
            c1 += idx2 * (v1 * v1)
        if v2 < math.inf:
            tp = (1.0 / 3.0) * (4 * v1 - v2)
            a += idx2 * 2.25
            b -= idx2 * 2 * 2.25 * tp
            c += idx2 * 2.25 * (tp * tp)
        elif v1 < math.inf:
            a += idx2
            b -= idx2 * 2 * v1
            c += idx2 * (v1 * v1)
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


@njit(cache=True, inline="always")
def _row(k, inv_nx):
    """k // nx without an integer division: exact while k is far below 2**40."""
    return int((k + 0.5) * inv_nx)


@njit(cache=True, inline="always")
def _crossing(phi, k, iy, ix, ny, nx, res):
    """scikit-fmm's initial distance of k when it borders a sign change of phi, or 0."""
    dsum = 0.0
    borders = False
    for axis in range(2):
        ld = 0.0
        for j in (-1, 1):
            m = _nb(k, iy, ix, axis, j, ny, nx)
            if m != -1 and phi[k] * phi[m] < 0:
                borders = True
                dd = res * phi[k] / (phi[k] - phi[m])
                if ld == 0 or ld > dd:
                    ld = dd
        if ld > 0:
            dsum += 1 / ld / ld
    if not borders:
        return 0.0
    if phi[k] < 0:
        return -math.sqrt(1 / dsum)
    return math.sqrt(1 / dsum)


@njit(cache=True, inline="always")
def _clip(v):
    """np.clip(v, -1, 1) (v is never NaN)."""
    if v < -1.0:
        return -1.0
    if v > 1.0:
        return 1.0
    return v


@njit(cache=True)
def clip_h(d, band):
    """h = np.clip(d / band, -1, 1), one pass (a new array)."""
    h = np.empty_like(d)
    for k in range(d.size):
        h[k] = _clip(d[k] / band)
    return h


@njit(cache=True)
def new_nodes(known, occ):
    """The nodes blocked in `occ` and not in `known` (flat), which takes them in; None
    when a node of `known` is free in `occ` (both flat, same size)."""
    n = 0
    for k in range(occ.size):
        if known[k] != occ[k]:
            if known[k]:
                return None
            n += 1
    out = np.empty(n, np.int64)
    j = 0
    for k in range(occ.size):
        if occ[k] and not known[k]:
            out[j] = k
            known[k] = True
            j += 1
    return out


BLOCK = 4  # cells: the new nodes' distance is bounded below block by block


@njit(cache=True)
def remarch(d, phi, st, pos, ny, nx, res, band, new, slack, h):
    """Re-march d where it can change after the nodes `new` (flat) became blocked.
    Returns the number of re-marched nodes, or -1 (d untouched, `st` clean) when the
    heap overflows."""
    # blocks of BLOCK x BLOCK cells holding a new node, and the region they can reach
    by_n = (ny + BLOCK - 1) // BLOCK
    bx_n = (nx + BLOCK - 1) // BLOCK
    cells = int(math.ceil(band / res)) + slack
    mark = np.zeros(by_n * bx_n, np.bool_)
    r0, r1, c0, c1 = ny, -1, nx, -1
    for i in range(new.size):
        iy = new[i] // nx
        ix = new[i] - iy * nx
        mark[(iy // BLOCK) * bx_n + ix // BLOCK] = True
        r0, r1, c0, c1 = min(r0, iy), max(r1, iy), min(c0, ix), max(c1, ix)
    nm = 0
    for b in range(mark.size):
        nm += mark[b]
    mb = np.empty(nm, np.int64)
    j = 0
    for b in range(mark.size):
        if mark[b]:
            mb[j] = b
            j += 1
    y0, y1 = max(r0 - cells, 0), min(r1 + cells, ny - 1)
    x0, x1 = max(c0 - cells, 0), min(c1 + cells, nx - 1)
    # per block of the region, a lower bound (m) of the distance from its nodes to the
    # new nodes: the least gap to a block holding one, gap(a, b) = (|a - b| - 1) BLOCK + 1
    # cells per axis (0 in the same row or column); per row of such blocks first the
    # least column gap from each column of the region, then per block the least over rows
    gy0, gy1, gx0, gx1 = y0 // BLOCK, y1 // BLOCK, x0 // BLOCK, x1 // BLOCK
    gw = gx1 - gx0 + 1
    rows = np.empty(nm, np.int64)  # the distinct block rows of the marked blocks, in order
    nr = 0
    for j in range(nm):
        my = mb[j] // bx_n
        if nr == 0 or rows[nr - 1] != my:
            rows[nr] = my
            nr += 1
    colgap = np.full((nr, gw), np.iinfo(np.int64).max, np.int64)
    r = -1
    for j in range(nm):
        my = mb[j] // bx_n
        mx = mb[j] - my * bx_n
        if r < 0 or rows[r] != my:
            r += 1
        for gx in range(gx0, gx1 + 1):
            dx = max(abs(gx - mx) - 1, 0) * BLOCK + (1 if gx != mx else 0)
            colgap[r, gx - gx0] = min(colgap[r, gx - gx0], dx * dx)
    low = np.empty((gy1 - gy0 + 1) * gw, np.float64)
    for gy in range(gy0, gy1 + 1):
        for gx in range(gx0, gx1 + 1):
            best = math.inf
            for r in range(nr):
                my = rows[r]
                dy = max(abs(gy - my) - 1, 0) * BLOCK + (1 if gy != my else 0)
                best = min(best, dy * dy + colgap[r, gx - gx0])
            low[(gy - gy0) * gw + gx - gx0] = math.sqrt(best) * res
    # the re-marched set: within min(|old d|, band) + slack cells of a new node
    nre = 0
    for iy in range(y0, y1 + 1):
        row = (iy // BLOCK - gy0) * gw - gx0
        for ix in range(x0, x1 + 1):
            k = iy * nx + ix
            if low[row + ix // BLOCK] <= min(abs(d[k]), band) + slack * res:
                st[k] = _FAR
                nre += 1
    re = np.empty(nre, np.int64)
    old = np.empty(nre, np.float64)
    i = 0
    for iy in range(y0, y1 + 1):
        for ix in range(x0, x1 + 1):
            k = iy * nx + ix
            if st[k] == _FAR:
                re[i] = k
                old[i] = d[k]
                i += 1
                # beside the contour: frozen at scikit-fmm's initial distance
                v = _crossing(phi, k, iy, ix, ny, nx, res)
                if v != 0.0:
                    d[k] = v
                    st[k] = _FROZEN
    # kept nodes within two steps of the set: frozen now (on the contour) or events
    ring = np.empty(8 * nre + 1, np.int64)
    nring = 0
    cap = 9 * nre + 64  # every node at most once: the set and its ring (<= 8 per node)
    hk = np.empty(cap, np.float64)
    hp = np.empty(cap, np.int64)
    hn = 0
    inv_nx = 1.0 / nx
    for i in range(nre):
        k = re[i]
        iy = _row(k, inv_nx)
        ix = k - iy * nx
        for axis in range(2):
            for j in (-2, -1, 1, 2):
                m = _nb(k, iy, ix, axis, j, ny, nx)
                if m == -1 or st[m] != _KEPT:  # in the set (far or frozen) or seen
                    continue
                my, mx = (iy + j, ix) if axis == 0 else (iy, ix + j)
                if _crossing(phi, m, my, mx, ny, nx, res) != 0.0:
                    st[m] = _FROZEN
                elif abs(d[m]) <= band:
                    st[m] = _EVENT
                    hn = _push(hk, hp, pos, hn, abs(d[m]), m)
                else:
                    continue
                ring[nring] = m
                nring += 1
    idx2 = 1.0 / res / res
    # scikit-fmm's initalizeNarrow: far nodes beside a frozen node
    for i in range(nre):
        k = re[i]
        if st[k] != _FAR:
            continue
        iy = _row(k, inv_nx)
        ix = k - iy * nx
        near = False
        for axis in range(2):
            for j in (-1, 1):
                m = _nb(k, iy, ix, axis, j, ny, nx)
                if m != -1 and st[m] == _FROZEN:
                    near = True
        if near:
            v = _update(d, phi, st, k, iy, ix, ny, nx, idx2)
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
            ay = _row(a, inv_nx)
            ax = a - ay * nx
            for axis in range(2):
                for j in (-1, 1):
                    m = _nb(a, ay, ax, axis, j, ny, nx)
                    if m == -1:
                        continue
                    my, mx = (ay + j, ax) if axis == 0 else (ay, ax + j)
                    sm = st[m]
                    if sm == _NARROW or sm == _FAR:
                        v = _update(d, phi, st, m, my, mx, ny, nx, idx2)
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
                        m2 = _nb(a, ay, ax, axis, 2 * j, ny, nx)
                        if m2 != -1 and st[m2] == _NARROW:
                            my, mx = (ay + 2 * j, ax) if axis == 0 else (ay, ax + 2 * j)
                            v = _update(d, phi, st, m2, my, mx, ny, nx, idx2)
                            if v != 0.0:
                                d[m2] = v
                                _set(hk, hp, pos, hn, abs(v), m2)
                if not ok:
                    break
            if not ok:
                break
    if not ok:  # heap overflow: restore d and clean up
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
