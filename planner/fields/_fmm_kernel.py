"""Re-marching the bare arrival time after nodes become blocked (numba, `cache=True`).

New obstacle nodes can only raise the travel time T, and only at nodes whose upwind
chain passes through them: a node q depends on its neighbour p along an axis when p is
the smaller of q's two neighbours on that axis and T(p) < T(q). `remarch` marks every
node reached from the new nodes through that relation (the shadow they cast, away from
the goal), forgets their T and marches them again from the unchanged nodes around them,
with the second-order upwind update (first order where the second node is missing or
not upwind), as scikit-fmm's travel_time does. Nodes it cannot reach stay +inf.

T is the flat (ny * nx) bare travel time (metres, +inf where not reached); `blocked` the
flat mask after the scan; `new` the flat indices of the newly blocked nodes.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit


@njit(cache=True)
def _axis(T, acc, k, step, lo_ok, hi_ok, lo2_ok, hi2_ok, h, order2):
    """(a, t) of one axis's upwind term a (T - t)^2, or (0, 0) when it has none."""
    t1 = math.inf
    s = 0
    if lo_ok and acc[k - step] and T[k - step] < t1:
        t1 = T[k - step]
        s = -1
    if hi_ok and acc[k + step] and T[k + step] < t1:
        t1 = T[k + step]
        s = 1
    if s == 0:
        return 0.0, 0.0
    if order2 and ((s < 0 and lo2_ok) or (s > 0 and hi2_ok)):
        k2 = k + 2 * s * step
        if acc[k2] and T[k2] <= t1:
            return 9.0 / (4.0 * h * h), (4.0 * t1 - T[k2]) / 3.0
    return 1.0 / (h * h), t1


@njit(cache=True)
def _solve(T, acc, k, ny, nx, h, order2):
    iy = k // nx
    ix = k - iy * nx
    ay, ty = _axis(T, acc, k, nx, iy > 0, iy < ny - 1, iy > 1, iy < ny - 2, h, order2)
    ax, tx = _axis(T, acc, k, 1, ix > 0, ix < nx - 1, ix > 1, ix < nx - 2, h, order2)
    best = math.inf
    if ay > 0:
        best = ty + 1.0 / math.sqrt(ay)
    if ax > 0:
        best = min(best, tx + 1.0 / math.sqrt(ax))
    if ay > 0 and ax > 0:
        A = ay + ax
        B = -2.0 * (ay * ty + ax * tx)
        C = ay * ty * ty + ax * tx * tx - 1.0
        disc = B * B - 4.0 * A * C
        if disc >= 0:
            t = (-B + math.sqrt(disc)) / (2.0 * A)
            if t >= max(ty, tx):
                best = min(best, t)
    return best


@njit(cache=True)
def remarch(T, blocked, new, ny, nx, h, order2):
    """Update T in place after `new` nodes became blocked; returns how many nodes were
    marched again and the bounding box (row0, row1, col0, col1) of the forgotten ones."""
    n = ny * nx
    inv = np.zeros(n, np.bool_)
    stack = np.empty(n, np.int64)
    top = 0
    for k in new:
        if not inv[k]:
            inv[k] = True
            stack[top] = k
            top += 1
    while top > 0:
        top -= 1
        p = stack[top]
        tp = T[p]
        iy = p // nx
        ix = p - iy * nx
        for d in range(4):
            if d == 0:
                ok, step, ok2 = iy > 0, -nx, iy > 1
            elif d == 1:
                ok, step, ok2 = iy < ny - 1, nx, iy < ny - 2
            elif d == 2:
                ok, step, ok2 = ix > 0, -1, ix > 1
            else:
                ok, step, ok2 = ix < nx - 1, 1, ix < nx - 2
            if not ok:
                continue
            q = p + step
            if inv[q] or blocked[q] or not T[q] > tp or not math.isfinite(T[q]):
                continue
            other = T[q + step] if ok2 else math.inf  # q's neighbour on the far side
            if tp <= other:
                inv[q] = True
                stack[top] = q
                top += 1
    acc = np.empty(n, np.bool_)
    r0, r1, c0, c1 = ny, -1, nx, -1
    for k in range(n):
        if inv[k]:
            iy = k // nx
            ix = k - iy * nx
            r0, r1, c0, c1 = min(r0, iy), max(r1, iy), min(c0, ix), max(c1, ix)
        if inv[k] or blocked[k]:
            T[k] = math.inf
        acc[k] = not inv[k] and math.isfinite(T[k])
    tent = np.full(n, math.inf)
    heap = [(0.0, np.int64(0))]
    heap.pop()
    marched = 0
    for k in range(n):
        if inv[k] and not blocked[k]:
            t = _solve(T, acc, k, ny, nx, h, order2)
            if t < tent[k]:
                tent[k] = t
                heapq.heappush(heap, (t, np.int64(k)))
    while len(heap) > 0:
        t, p = heapq.heappop(heap)
        if acc[p] or t > tent[p]:
            continue
        acc[p] = True
        T[p] = t
        marched += 1
        iy = p // nx
        ix = p - iy * nx
        for d in range(4):
            if d == 0:
                ok, q = iy > 0, p - nx
            elif d == 1:
                ok, q = iy < ny - 1, p + nx
            elif d == 2:
                ok, q = ix > 0, p - 1
            else:
                ok, q = ix < nx - 1, p + 1
            if ok and inv[q] and not acc[q] and not blocked[q]:
                tq = _solve(T, acc, q, ny, nx, h, order2)
                if tq < tent[q]:
                    tent[q] = tq
                    heapq.heappush(heap, (tq, np.int64(q)))
    return marched, r0, r1, c0, c1
