"""Re-marching the bare arrival time after nodes become blocked, and finishing it where
it changed (numba, `cache=True`).

New obstacle nodes can only raise the travel time T, and only at nodes whose upwind
inputs rose. `remarch` finds those nodes lazily, in the order of their old T: a node is
checked when it is the downwind neighbour of a node that was re-opened, and re-opened
(its T forgotten and marched again) only if one of its upwind inputs (a 4-neighbour
with a smaller old T, or the second node of a second-order stencil) is blocked now, still
open, or was re-marched to a value more than `STOP_TOL` away from its old one. A re-marched
node that came back to its old value stops the wave there, so the work follows the nodes
whose T really changes, not the whole shadow the new nodes cast away from the goal.
The re-opened nodes are marched from the unchanged nodes around them with the
second-order upwind update (first order where the second node is missing or not upwind),
as scikit-fmm's travel_time does. Nodes the march cannot reach again stay +inf.

Why checks in old-T order are enough: a node's value depends only on neighbours with a
smaller value, and every value only rises, so by the time the check of a node with old
value v is due (heap key v, checks before marches at equal keys) every input it had is
either untouched, open (it rose above v: the node is re-opened) or final. A re-opened
node's open neighbours are re-solved, so no tentative value keeps a forgotten input.

T is the flat (ny * nx) bare travel time (metres, +inf where not reached, so at every
blocked node); `blocked` the flat mask after the scan (the kernel reads the blocked nodes
from T's +inf and `new`); `new` the flat indices of the newly blocked nodes. The work
arrays (`Work`) are kept between calls and only the touched nodes reset. The heap holds
one entry per node (its slot in `pos`; a tentative time that changes moves the entry).

Nearly every re-opened node does change: over the first 60 scans of the 1,001 x 1,001
archipelago (about 120,000 nodes a scan) all but 0.01 % of the re-marched nodes moved,
59 % by more than 0.1 % of T (a newly seen island lengthens every path behind it), so a
looser stop tolerance saves little: relative 1e-4 marched 27 % fewer nodes for 19 % less
CPU over 80 scans, its error (0.09 % there against 0.06 %) adding up scan after scan.

`finish_changed` then writes `finish_arrival`'s values (arrival_time.py) at the changed
nodes and at the obstacle nodes within EXTEND_CELLS of them, equal to the whole-map
finish to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.fields._heap import FLAG, NODE_MASK
from planner.fields._heap import push as _push
from planner.fields._heap import sift_down as _sift_down
from planner.fields._heap import sift_up as _sift_up

STOP_TOL = 1e-6  # m: a re-marched node this close to its old T is unchanged (the wave stops)

# a node's state in one re-march: _QUEUED is valid with its check due, _CHECKED valid and
# checked (never queued again, so `touched` holds every node at most once)
_VALID, _OPEN, _FINAL, _BLOCKED, _QUEUED, _CHECKED = 0, 1, 2, 3, 4, 5

_KIND = FLAG  # a march event's payload: node + _KIND (after checks)
_NODE = NODE_MASK  # payload & _NODE: the node


@njit(cache=True)
def _pop(hk, hp, pos, n):
    """Remove the smallest entry of the heap (n > 0); returns (key, payload, n - 1)."""
    key, payload = hk[0], hp[0]
    pos[payload & _NODE] = -1
    n -= 1
    if n > 0:
        _sift_down(hk, hp, pos, n, 0, hk[n], hp[n])
    return key, payload, n


@njit(cache=True)
def _rekey(hk, hp, pos, n, q, key):
    """Node q's entry takes the key `key` (+inf: the entry is removed); returns n."""
    i = pos[q]
    if n <= 0:
        return n
    payload = hp[i]
    if key == math.inf:
        pos[q] = -1
        n -= 1
        if i == n:
            return n
        key, payload = hk[n], hp[n]
    if key < hk[i] or (key == hk[i] and payload < hp[i]):
        _sift_up(hk, hp, pos, i, key, payload)
    else:
        _sift_down(hk, hp, pos, n, i, key, payload)
    return n


@njit(cache=True)
def _axis(T, k, step, lo_ok, hi_ok, lo2_ok, hi2_ok, h, order2):
    """(a, t) of one axis's upwind term a (T - t)^2, or (0, 0) when it has none.
    A node takes part when its T is finite (open and blocked nodes are +inf)."""
    t1 = math.inf
    s = 0
    if lo_ok and T[k - step] < t1:
        t1 = T[k - step]
        s = -1
    if hi_ok and T[k + step] < t1:
        t1 = T[k + step]
        s = 1
    if s == 0:
        return 0.0, 0.0
    if order2 and ((s < 0 and lo2_ok) or (s > 0 and hi2_ok)):
        k2 = k + 2 * s * step
        if T[k2] <= t1:
            return 9.0 / (4.0 * h * h), (4.0 * t1 - T[k2]) / 3.0
    return 1.0 / (h * h), t1


@njit(cache=True)
def _solve(T, k, ny, nx, h, order2):
    iy = k // nx
    ix = k - iy * nx
    ay, ty = _axis(T, k, nx, iy > 0, iy < ny - 1, iy > 1, iy < ny - 2, h, order2)
    ax, tx = _axis(T, k, 1, ix > 0, ix < nx - 1, ix > 1, ix < nx - 2, h, order2)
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
def _neighbour(k, iy, ix, d, ny, nx):
    """The node `d` steps away from k = (iy, ix) (d in 0..7: -y, +y, -x, +x, then the
    same two steps), or -1."""
    n = 1 if d < 4 else 2
    a = d & 3
    if a == 0:
        return k - n * nx if iy >= n else -1
    if a == 1:
        return k + n * nx if iy < ny - n else -1
    if a == 2:
        return k - n if ix >= n else -1
    return k + n if ix < nx - n else -1


@njit(cache=True)
def _depends(T, told, st, s, ny, nx, tol):
    """Whether one of s's upwind inputs rose (conservative: both 4-neighbours of an axis
    when smaller, and the far node of each second-order stencil): an input rose when it
    is blocked or open now, or was re-marched more than `tol` away from its old value.
    (Old values and the test written out here: a helper taking the three arrays costs
    tens of ns a call, numba does not inline it.)"""
    v = T[s]
    iy = s // nx
    ix = s - iy * nx
    for d in range(4):
        m = _neighbour(s, iy, ix, d, ny, nx)
        if m < 0:
            continue
        sm = st[m]
        om = T[m] if sm == _VALID or sm >= _QUEUED else told[m]
        if not om < v:
            continue
        if sm == _OPEN or sm == _BLOCKED or (sm == _FINAL and abs(T[m] - told[m]) > tol):
            return True
        m2 = _neighbour(s, iy, ix, d + 4, ny, nx)
        if m2 < 0:
            continue
        s2 = st[m2]
        o2 = T[m2] if s2 == _VALID or s2 >= _QUEUED else told[m2]
        if o2 <= om and (s2 == _OPEN or s2 == _BLOCKED
                         or (s2 == _FINAL and abs(T[m2] - told[m2]) > tol)):
            return True
    return False


@njit(cache=True)
def _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k, state, ny, nx, h,
          order2):
    """Forget k's value (state _OPEN or _BLOCKED): queue the checks of its downwind
    neighbours, re-solve its open neighbours, queue its own march. Returns (nt, hn)."""
    v = T[k]
    if st[k] == _VALID:  # a queued node is in `touched` already
        touched[nt] = k
        nt += 1
    told[k] = v
    st[k] = state
    T[k] = math.inf
    iy = k // nx
    ix = k - iy * nx
    for d in range(8):
        q = _neighbour(k, iy, ix, d, ny, nx)
        if q < 0:
            continue
        if st[q] == _VALID and T[q] > v and T[q] < math.inf:
            st[q] = _QUEUED
            touched[nt] = q
            nt += 1
            hn = _push(hk, hp, pos, hn, T[q], q)
        elif st[q] == _OPEN and v <= tent[q]:  # (k's value above q's: q never used it)
            t = _solve(T, q, ny, nx, h, order2)
            if t != tent[q]:
                tent[q] = t
                if pos[q] >= 0:
                    hn = _rekey(hk, hp, pos, hn, q, t)
                elif t < math.inf:
                    hn = _push(hk, hp, pos, hn, t, q + _KIND)
    if state == _OPEN:
        t = _solve(T, k, ny, nx, h, order2)
        tent[k] = t
        if t < math.inf:
            hn = _push(hk, hp, pos, hn, t, k + _KIND)
    return nt, hn


@njit(cache=True)
def remarch_work(T, blocked, new, ny, nx, h, order2, st, told, tent, touched, hk, hp,
                 pos, tol):
    """Update T in place after `new` nodes became blocked, with the work arrays `st`
    (uint8, all 0 on entry and on return), `told`, `tent` (float) and `touched` (int64),
    each of ny * nx, the heap's `hk` (float) and `hp` (int64) and `pos` (int64, ny * nx,
    all -1 on entry and on return). Returns (nodes marched again, nc): the nc nodes whose
    T changed (re-marched to another value, blocked, or +inf) are then touched[:nc];
    marched is -1 when the heap ran full (T is then part-updated: march it afresh)."""
    hn = 0
    nt = 0
    for k in new:
        if st[k] == _VALID or st[k] == _QUEUED:  # queued by a new node next to it
            if T[k] < math.inf:
                nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k,
                               _BLOCKED, ny, nx, h, order2)
            else:
                told[k] = math.inf
                st[k] = _BLOCKED
                touched[nt] = k
                nt += 1
    marched = 0
    while hn > 0:
        key, p, hn = _pop(hk, hp, pos, hn)
        if p < _KIND:  # a check at p's old value
            if st[p] == _QUEUED:
                if _depends(T, told, st, p, ny, nx, tol):
                    nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, p,
                                   _OPEN, ny, nx, h, order2)
                else:
                    st[p] = _CHECKED
            continue
        p -= _KIND
        if st[p] != _OPEN:
            continue
        st[p] = _FINAL
        T[p] = key
        marched += 1
        iy = p // nx
        ix = p - iy * nx
        for d in range(4):
            q = _neighbour(p, iy, ix, d, ny, nx)
            if q >= 0 and st[q] == _OPEN:
                tq = _solve(T, q, ny, nx, h, order2)
                if tq < tent[q]:
                    tent[q] = tq
                    if pos[q] >= 0:
                        hn = _rekey(hk, hp, pos, hn, q, tq)
                    else:
                        hn = _push(hk, hp, pos, hn, tq, q + _KIND)
    full = hn < 0
    nc = 0
    for i in range(nt):
        k = touched[i]
        pos[k] = -1  # every node that had a heap entry is in `touched`
        if st[k] == _CHECKED:  # unchanged
            st[k] = _VALID
            continue
        if st[k] != _FINAL or T[k] != told[k]:  # any change: the finish rewrites it
            touched[nc] = k  # the changed nodes, first in `touched` (nc <= i)
            nc += 1
        if st[k] == _OPEN:  # not reached again: sealed off from the goal
            T[k] = math.inf
        st[k] = _VALID
    for k in new:
        T[k] = math.inf
    return (-1 if full else marched), nc


class Work:
    """The kernel's work arrays for one grid, kept between calls."""

    def __init__(self, n: int):
        self.st = np.zeros(n, np.uint8)
        self.told = np.empty(n)
        self.tent = np.empty(n)
        self.touched = np.empty(n, np.int64)
        self.hk = np.empty(n + 1024)  # the heap (a node has one entry at most): keys,
        # payloads (node, + _KIND: march)
        self.hp = np.empty(n + 1024, np.int64)
        self.pos = np.full(n, -1, np.int64)  # a node's heap slot, -1: none
        self.mark = np.zeros(n, np.uint8)  # the finish's (finish_changed)
        self.near = np.zeros(n, np.uint8)  # within EXTEND_CELLS of a blocked node
        self.todo = np.empty(n, np.int64)


def remarch(T, blocked, new, ny, nx, h, order2, work: Work | None = None,
            tol: float = STOP_TOL):
    """Update T in place after `new` nodes became blocked; returns how many nodes were
    marched again (-1: the heap ran full, march afresh) and how many changed (the first
    of `work.touched`)."""
    work = work or Work(ny * nx)
    return remarch_work(T, blocked, np.asarray(new, np.int64), ny, nx, float(h),
                        bool(order2), work.st, work.told, work.tent, work.touched, work.hk,
                        work.hp, work.pos, tol)


@njit(cache=True)
def finite_max(T):
    """The largest finite value of T (0 when none)."""
    best = -math.inf
    for v in T:
        if v < math.inf and v > best:
            best = v
    return best if best > -math.inf else 0.0


@njit(cache=True)
def _continued(T, blocked, phi, k, ny, nx, res, r0, cells):
    """finish_arrival's continuation at the unreached node k (continue_into): the largest
    finished time of the reached nodes at k's 4-neighbour distance d <= cells from it (d
    the smallest such), plus one cell d times; +inf when none is that close."""
    iy = k // nx
    ix = k - iy * nx
    for d in range(1, cells + 1):
        best = -math.inf
        for dy in range(-d, d + 1):
            y = iy + dy
            if y < 0 or y >= ny:
                continue
            w = d - abs(dy)
            for x in (ix - w, ix + w):
                if x < 0 or x >= nx:
                    continue
                q = y * nx + x
                if phi[q] < 0 and not blocked[q]:
                    best = max(best, phi[q] + r0)
                elif T[q] < math.inf:
                    best = max(best, T[q] + r0)
                if w == 0:
                    break
        if best > -math.inf:
            for _ in range(d):  # one step at a time, as the dilation adds them
                best += res
            return best
    return math.inf


@njit(cache=True)
def finish_changed(T, blocked, phi, changed, ny, nx, res, r0, cells, out, old_unreach,
                   unreach, near, mark, todo):
    """`finish_arrival`'s values written into `out` (the previous finish, its unreachable
    value `old_unreach`) after the bare times T of the `changed` nodes moved: out's old
    unreachable value replaced by `unreach` (when it differs); the goal disc, T + r0 or
    the unreachable value at the changed nodes; the continuation at every unreached
    blocked node within `cells` of one. The finish at a node reads only the nodes within
    `cells` 4-neighbour steps, so the others keep their values. `near` (uint8) marks the
    nodes within `cells` of a blocked one (`mark_near`), the only ones with such nodes
    around them; `mark` (uint8, all 0 on entry and return) and `todo` (int64), one per
    node, list the nodes to finish once."""
    if old_unreach != unreach:
        for i in range(out.size):
            if out[i] == old_unreach:
                out[i] = unreach
    nd = 0
    for i in range(changed.size):
        k = changed[i]
        if near[k] == 0:
            if mark[k] == 0:
                mark[k] = 1
                todo[nd] = k
                nd += 1
            continue
        iy = k // nx
        ix = k - iy * nx
        for dy in range(-cells, cells + 1):
            y = iy + dy
            if y < 0 or y >= ny:
                continue
            w = cells - abs(dy)
            for x in range(max(ix - w, 0), min(ix + w + 1, nx)):
                q = y * nx + x
                if mark[q] == 0 and (q == k or (blocked[q] and T[q] == math.inf)):
                    mark[q] = 1
                    todo[nd] = q
                    nd += 1
    for i in range(nd):
        q = todo[i]
        mark[q] = 0
        if phi[q] < 0 and not blocked[q]:
            out[q] = phi[q] + r0
        elif T[q] < math.inf:
            out[q] = T[q] + r0
        elif blocked[q]:
            v = _continued(T, blocked, phi, q, ny, nx, res, r0, cells)
            out[q] = v if v < math.inf else unreach
        else:
            out[q] = unreach


@njit(cache=True)
def changed_max(T, changed, told, top):
    """The largest finite value of T after the `changed` nodes moved from `told`, given the
    largest before (`top`): the whole-map scan only when a node at the old largest value
    fell or was removed."""
    best = top
    for i in range(changed.size):
        k = changed[i]
        if told[k] == top and not (told[k] <= T[k] < math.inf):
            return finite_max(T)
        if T[k] < math.inf and T[k] > best:
            best = T[k]
    return best


@njit(cache=True)
def mark_near(nodes, ny, nx, cells, near):
    """Set `near` (uint8, flat) at every node within `cells` 4-neighbour steps of `nodes`."""
    for k in nodes:
        iy = k // nx
        ix = k - iy * nx
        for dy in range(max(-cells, -iy), min(cells, ny - 1 - iy) + 1):
            w = cells - abs(dy)
            row = (iy + dy) * nx
            for x in range(max(ix - w, 0), min(ix + w + 1, nx)):
                near[row + x] = 1


@njit(cache=True)
def newly_blocked(before, after, near_goal, out):
    """The nodes blocked in `after` but not in `before` (flat bool masks) into `out`,
    `before` updated to `after`; returns their count, or -1 (before untouched) when a
    node was removed or a new one lies in `near_goal`."""
    n = 0
    for i in range(after.size):
        if after[i] != before[i]:
            if before[i] or near_goal[i]:
                return -1
            out[n] = i
            n += 1
    for i in range(n):
        before[out[i]] = True
    return n
