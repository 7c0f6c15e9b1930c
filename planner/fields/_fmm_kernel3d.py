"""Re-marching the bare arrival time of a 3D grid after nodes become blocked (numba,
`cache=True`): `_fmm_kernel.remarch_work` with a third axis and a spacing per axis.

The same lazy, check-driven re-march (the 2D module says why checking nodes in the
order of their old T finds exactly the nodes whose T rises, and how the lazy mode
pauses the march once T is final on the read set): a node's upwind inputs are its six
face neighbours and the far nodes of the second-order stencils; the update solves the
upwind quadratic over every subset of the axes with an upwind neighbour (one, two or
all three, each axis weighted by 1 / dx^2 of its own spacing) and takes the least root
that is not below the inputs it used, as the 2D update does over one or two axes. The
read set is a box of nodes (iz0, iz1, iy0, iy1, ix0, ix1). The work arrays are the 2D
kernel's `Work` (flat, one entry per node).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.fields._distance_kernel3d import _coords
from planner.fields._fmm_kernel import (
    _BLOCKED,
    _CHECKED,
    _FINAL,
    _KIND,
    _NODE,
    _OPEN,
    _QUEUED,
    _VALID,
    STOP_TOL,
    Work,
    _axis,
    _pop,
    _rekey,
)
from planner.fields._heap import push as _push

__all__ = ["Work", "remarch", "box_state", "STOP_TOL", "_NODE"]


@njit(cache=True, inline="always")
def _pair(a1, t1, a2, t2):
    """The two-axis root of a1 (T - t1)^2 + a2 (T - t2)^2 = 1 when upwind of both, or inf."""
    A = a1 + a2
    B = -2.0 * (a1 * t1 + a2 * t2)
    C = a1 * t1 * t1 + a2 * t2 * t2 - 1.0
    disc = B * B - 4.0 * A * C
    if disc >= 0:
        t = (-B + math.sqrt(disc)) / (2.0 * A)
        if t >= max(t1, t2):
            return t
    return math.inf


@njit(cache=True, nogil=True)
def _solve(T, k, nz, ny, nx, hz, h, order2):
    s = ny * nx
    iz = k // s
    r = k - iz * s
    iy = r // nx
    ix = r - iy * nx
    az, tz = _axis(T, k, s, iz > 0, iz < nz - 1, iz > 1, iz < nz - 2, hz, order2)
    ay, ty = _axis(T, k, nx, iy > 0, iy < ny - 1, iy > 1, iy < ny - 2, h, order2)
    ax, tx = _axis(T, k, 1, ix > 0, ix < nx - 1, ix > 1, ix < nx - 2, h, order2)
    best = math.inf
    if az > 0:
        best = tz + 1.0 / math.sqrt(az)
    if ay > 0:
        best = min(best, ty + 1.0 / math.sqrt(ay))
    if ax > 0:
        best = min(best, tx + 1.0 / math.sqrt(ax))
    if ay > 0 and ax > 0:
        best = min(best, _pair(ay, ty, ax, tx))
    if az > 0 and ay > 0:
        best = min(best, _pair(az, tz, ay, ty))
    if az > 0 and ax > 0:
        best = min(best, _pair(az, tz, ax, tx))
    if az > 0 and ay > 0 and ax > 0:
        A = az + ay + ax
        B = -2.0 * (az * tz + ay * ty + ax * tx)
        C = az * tz * tz + ay * ty * ty + ax * tx * tx - 1.0
        disc = B * B - 4.0 * A * C
        if disc >= 0:
            t = (-B + math.sqrt(disc)) / (2.0 * A)
            if t >= max(tz, max(ty, tx)):
                best = min(best, t)
    return best


@njit(cache=True, inline="always")
def _neighbour(k, iz, iy, ix, d, nz, ny, nx):
    """The node `d` steps away from k = (iz, iy, ix) (d in 0..11: -z, +z, -y, +y, -x, +x,
    then the same two steps), or -1."""
    n = 1 if d < 6 else 2
    a = d % 6
    if a == 0:
        return k - n * ny * nx if iz >= n else -1
    if a == 1:
        return k + n * ny * nx if iz < nz - n else -1
    if a == 2:
        return k - n * nx if iy >= n else -1
    if a == 3:
        return k + n * nx if iy < ny - n else -1
    if a == 4:
        return k - n if ix >= n else -1
    return k + n if ix < nx - n else -1


@njit(cache=True, nogil=True)
def _depends(T, told, st, s, nz, ny, nx, tol):
    """Whether one of s's upwind inputs rose (the 2D kernel's test over six neighbours)."""
    v = T[s]
    iz, iy, ix = _coords(s, ny, nx)
    for d in range(6):
        m = _neighbour(s, iz, iy, ix, d, nz, ny, nx)
        if m < 0:
            continue
        sm = st[m]
        om = T[m] if sm == _VALID or sm >= _QUEUED else told[m]
        if not om < v:
            continue
        if sm == _OPEN or sm == _BLOCKED or (sm == _FINAL and abs(T[m] - told[m]) > tol):
            return True
        m2 = _neighbour(s, iz, iy, ix, d + 6, nz, ny, nx)
        if m2 < 0:
            continue
        s2 = st[m2]
        o2 = T[m2] if s2 == _VALID or s2 >= _QUEUED else told[m2]
        if o2 <= om and (s2 == _OPEN or s2 == _BLOCKED
                         or (s2 == _FINAL and abs(T[m2] - told[m2]) > tol)):
            return True
    return False


@njit(cache=True, nogil=True)
def _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k, state, nz, ny, nx, hz, h,
          order2):
    """Forget k's value (state _OPEN or _BLOCKED): queue the checks of its downwind
    neighbours, re-solve its open neighbours, queue its own march. Returns (nt, hn)."""
    v = T[k]
    if st[k] == _VALID:
        touched[nt] = k
        nt += 1
    told[k] = v
    st[k] = state
    T[k] = math.inf
    iz, iy, ix = _coords(k, ny, nx)
    for d in range(12):
        q = _neighbour(k, iz, iy, ix, d, nz, ny, nx)
        if q < 0:
            continue
        if st[q] == _VALID and T[q] > v and T[q] < math.inf:
            st[q] = _QUEUED
            touched[nt] = q
            nt += 1
            hn = _push(hk, hp, pos, hn, T[q], q)
        elif st[q] == _OPEN and v <= tent[q]:
            t = _solve(T, q, nz, ny, nx, hz, h, order2)
            if t != tent[q]:
                tent[q] = t
                if pos[q] >= 0:
                    hn = _rekey(hk, hp, pos, hn, q, t)
                elif t < math.inf:
                    hn = _push(hk, hp, pos, hn, t, q + _KIND)
    if state == _OPEN:
        t = _solve(T, k, nz, ny, nx, hz, h, order2)
        tent[k] = t
        if t < math.inf:
            hn = _push(hk, hp, pos, hn, t, k + _KIND)
    return nt, hn


@njit(cache=True, nogil=True)
def box_state(T, st, ny, nx, box):
    """(how many nodes of the read set `box` are open, the largest finite T among them)."""
    n = 0
    top = -math.inf
    s = ny * nx
    for iz in range(box[0], box[1] + 1):
        for iy in range(box[2], box[3] + 1):
            row = iz * s + iy * nx
            for k in range(row + box[4], row + box[5] + 1):
                if st[k] == _OPEN:
                    n += 1
                elif T[k] < math.inf and T[k] > top:
                    top = T[k]
    return n, top


@njit(cache=True, inline="always")
def _inside(k, ny, nx, box):
    iz, iy, ix = _coords(k, ny, nx)
    return (box[0] <= iz <= box[1] and box[2] <= iy <= box[3]
            and box[4] <= ix <= box[5])


@njit(cache=True, nogil=True)
def remarch_work(T, new, nz, ny, nx, hz, h, order2, st, told, tent, touched, hk, hp, pos,
                 tol, box, hn, paused, nu):
    """`_fmm_kernel.remarch_work` on the 3D grid (its contract, with `hz` the vertical and
    `h` the horizontal spacing, `box` six bounds)."""
    lazy = box[0] <= box[1]
    nt = 0
    for k in new:
        if st[k] == _OPEN:
            if pos[k] >= 0:
                hn = _rekey(hk, hp, pos, hn, k, math.inf)
            st[k] = _BLOCKED
            paused[k] = 2
            touched[nt] = k
            nt += 1
            nu -= 1
            continue
        if lazy and st[k] == _QUEUED:
            hn = _rekey(hk, hp, pos, hn, k, math.inf)
        if st[k] == _VALID or st[k] == _QUEUED:
            if T[k] < math.inf:
                nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k,
                               _BLOCKED, nz, ny, nx, hz, h, order2)
            else:
                told[k] = math.inf
                st[k] = _BLOCKED
                touched[nt] = k
                nt += 1
    nread = 0
    top = -math.inf
    if lazy:
        nread, top = box_state(T, st, ny, nx, box)
        if new.size == 0:
            top = -math.inf
    marched = 0
    while hn > 0:
        if lazy and nread == 0 and hk[0] > top:
            break
        key, p, hn = _pop(hk, hp, pos, hn)
        if p < _KIND:
            if st[p] == _QUEUED:
                if _depends(T, told, st, p, nz, ny, nx, tol):
                    nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, p,
                                   _OPEN, nz, ny, nx, hz, h, order2)
                    if lazy and _inside(p, ny, nx, box):
                        nread += 1
                else:
                    st[p] = _CHECKED
            continue
        p -= _KIND
        if st[p] != _OPEN:
            continue
        st[p] = _FINAL
        T[p] = key
        marched += 1
        if lazy and paused[p] == 1:
            paused[p] = 2
            touched[nt] = p
            nt += 1
            nu -= 1
        iz, iy, ix = _coords(p, ny, nx)
        if lazy and (box[0] <= iz <= box[1] and box[2] <= iy <= box[3]
                     and box[4] <= ix <= box[5]):
            nread -= 1
            top = max(top, key)
        for d in range(6):
            q = _neighbour(p, iz, iy, ix, d, nz, ny, nx)
            if q >= 0 and st[q] == _OPEN:
                tq = _solve(T, q, nz, ny, nx, hz, h, order2)
                if tq < tent[q]:
                    tent[q] = tq
                    if pos[q] >= 0:
                        hn = _rekey(hk, hp, pos, hn, q, tq)
                    else:
                        hn = _push(hk, hp, pos, hn, tq, q + _KIND)
    full = hn < 0
    stopped = lazy and hn > 0
    if stopped:
        i = 0
        while i < nt:
            k = touched[i]
            i += 1
            if st[k] == _QUEUED:
                hn = _rekey(hk, hp, pos, hn, k, math.inf)
                nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k, _OPEN,
                               nz, ny, nx, hz, h, order2)
        full = hn < 0
        stopped = not full
    if lazy and not stopped and nu > 0:
        for k in range(st.size):
            if st[k] == _OPEN and paused[k] == 1:
                paused[k] = 2
                touched[nt] = k
                nt += 1
    nc = 0
    if not stopped:
        nu = 0
    for i in range(nt):
        k = touched[i]
        if stopped and st[k] == _OPEN:
            paused[k] = 1
            nu += 1
            continue
        pos[k] = -1
        if st[k] == _CHECKED:
            st[k] = _VALID
            continue
        if st[k] != _FINAL or T[k] != told[k] or paused[k] == 2:
            touched[nc] = k
            nc += 1
        if st[k] == _OPEN:
            T[k] = math.inf
        st[k] = _VALID
        if lazy:
            paused[k] = 0
    for k in new:
        T[k] = math.inf
    return (-1 if full else marched), nc, (hn if stopped else 0), nu


_EAGER = np.array([1, 0, 0, 0, 0, 0], np.int64)  # an empty read set: march to the end


def remarch(T, new, shape, spacing, order2, work: Work, tol: float = STOP_TOL,
            box: np.ndarray | None = None):
    """Update the flat bare times T in place after `new` nodes became blocked, on a grid
    of `shape` (nz, ny, nx) and `spacing` (dz, res, res); returns (nodes marched again
    or -1 when the heap ran full, how many changed: the first of `work.touched`). With a
    read set `box` the march pauses once it is final there."""
    if box is None and work.nu:
        raise ValueError("remarch: a paused march goes on only with a read set (box)")
    nz, ny, nx = shape
    marched, nc, work.hn, work.nu = remarch_work(
        T, np.asarray(new, np.int64), nz, ny, nx, float(spacing[0]), float(spacing[1]),
        bool(order2), work.st, work.told, work.tent, work.touched, work.hk, work.hp,
        work.pos, tol, _EAGER if box is None else np.asarray(box, np.int64), work.hn,
        work.paused, work.nu)
    return marched, nc
