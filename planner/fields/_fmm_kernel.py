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

`_fmm_finish.finish_changed` then writes `finish_arrival`'s values (arrival_time.py) at
the changed nodes and at the obstacle nodes within EXTEND_CELLS of them, equal to the
whole-map finish to the bit.

Lazy (a read set given, `remarch_work`): the march pauses as soon as T is final where
the planner reads it, and goes on from there at the next call (method page, section 8).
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
def box_state(T, st, nx, box):
    """(how many nodes of the read set `box` (iy0, iy1, ix0, ix1: a rectangle of nodes)
    are open, the largest finite T among them)."""
    n = 0
    top = -math.inf
    for iy in range(box[0], box[1] + 1):
        for k in range(iy * nx + box[2], iy * nx + box[3] + 1):
            if st[k] == _OPEN:
                n += 1
            elif T[k] < math.inf and T[k] > top:
                top = T[k]
    return n, top


@njit(cache=True)
def remarch_work(T, blocked, new, ny, nx, h, order2, st, told, tent, touched, hk, hp,
                 pos, tol, box, hn, paused, nu):
    """Update T in place after `new` nodes became blocked, with the work arrays `st`
    (uint8, all 0 on entry and on return but at the paused nodes), `told`, `tent` (float)
    and `touched` (int64), each of ny * nx, the heap's `hk` (float) and `hp` (int64) and
    `pos` (int64, ny * nx, -1 on entry and on return but at the paused nodes' entries).
    Returns (nodes marched again, nc, hn, nu): the nc nodes whose T changed (re-marched
    to another value, blocked, or +inf) are then touched[:nc]; marched is -1 when the
    heap ran full (T is then part-updated: march it afresh).

    Eager (box empty: box[0] > box[1]) the march runs until the heap is empty. Lazy,
    `box` is the read set (the nodes the planner can read this step) and the march stops
    as soon as none of them is open and the heap's smallest key exceeds their largest
    finite T (a valid node below the smallest key is never checked again: checks are
    keyed by the node's own value and pushed above the key being popped). The nodes
    still queued then are opened without their check (a flood through the valid nodes
    downwind of them, so no valid node keeps a value computed from an opened one), and
    the open nodes are a paused march: state open, `tent`, their heap entries (the first
    `hn` of the heap), `paused` (uint8: 1 at each of the `nu` paused nodes) kept for the
    next call, which goes on with the same rule (a new blocked node among them leaves
    the march); their T is +inf and they join `touched` and the changed list (their
    finish is stale) only when they are marched, blocked or found unreachable. `new`
    empty resumes the paused march alone (no check is pending then) until no read-set
    node is open."""
    lazy = box[0] <= box[1]
    nt = 0  # (paused[k] 2: paused in an earlier call, in `touched` now, changed)
    for k in new:
        if st[k] == _OPEN:  # a paused node: it leaves the march
            if pos[k] >= 0:
                hn = _rekey(hk, hp, pos, hn, k, math.inf)
            st[k] = _BLOCKED
            paused[k] = 2
            touched[nt] = k
            nt += 1
            nu -= 1
            continue
        if lazy and st[k] == _QUEUED:  # its check would be skipped: dropped now, since
            hn = _rekey(hk, hp, pos, hn, k, math.inf)  # the heap outlives the call
        if st[k] == _VALID or st[k] == _QUEUED:  # queued by a new node next to it
            if T[k] < math.inf:
                nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k,
                               _BLOCKED, ny, nx, h, order2)
            else:
                told[k] = math.inf
                st[k] = _BLOCKED
                touched[nt] = k
                nt += 1
    nread = 0
    top = -math.inf  # (no check can be pending without new nodes: the open ones decide)
    if lazy:
        nread, top = box_state(T, st, nx, box)
        if new.size == 0:
            top = -math.inf
    marched = 0
    while hn > 0:
        if lazy and nread == 0 and hk[0] > top:
            break
        key, p, hn = _pop(hk, hp, pos, hn)
        if p < _KIND:  # a check at p's old value
            if st[p] == _QUEUED:
                if _depends(T, told, st, p, ny, nx, tol):
                    nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, p,
                                   _OPEN, ny, nx, h, order2)
                    if lazy and _inside(p, nx, box):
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
        if lazy and paused[p] == 1:  # paused in an earlier call: touched now
            paused[p] = 2
            touched[nt] = p
            nt += 1
            nu -= 1
        iy = p // nx
        ix = p - iy * nx
        if lazy and box[0] <= iy <= box[1] and box[2] <= ix <= box[3]:
            nread -= 1
            top = max(top, key)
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
    stopped = lazy and hn > 0
    if stopped:  # open every queued node (its check undecided), and so on downwind
        i = 0
        while i < nt:
            k = touched[i]
            i += 1
            if st[k] == _QUEUED:
                hn = _rekey(hk, hp, pos, hn, k, math.inf)
                nt, hn = _open(T, told, st, tent, touched, nt, hk, hp, pos, hn, k, _OPEN,
                               ny, nx, h, order2)
        full = hn < 0
        stopped = not full
    if lazy and not stopped and nu > 0:  # the march ended: the paused nodes left open
        for k in range(st.size):  # were not reached (sealed off); rare, so a scan
            if st[k] == _OPEN and paused[k] == 1:
                paused[k] = 2
                touched[nt] = k
                nt += 1
    nc = 0
    if not stopped:
        nu = 0
    for i in range(nt):
        k = touched[i]
        if stopped and st[k] == _OPEN:  # opened now, paused: its heap entry kept
            paused[k] = 1
            nu += 1
            continue
        pos[k] = -1  # every node that had a heap entry is in `touched`
        if st[k] == _CHECKED:  # unchanged
            st[k] = _VALID
            continue
        if st[k] != _FINAL or T[k] != told[k] or paused[k] == 2:  # the finish rewrites it
            touched[nc] = k  # the changed nodes, first in `touched` (nc <= i)
            nc += 1
        if st[k] == _OPEN:  # not reached again: sealed off from the goal
            T[k] = math.inf
        st[k] = _VALID
        if lazy:
            paused[k] = 0
    for k in new:
        T[k] = math.inf
    return (-1 if full else marched), nc, (hn if stopped else 0), nu


@njit(cache=True)
def _inside(k, nx, box):
    iy = k // nx
    ix = k - iy * nx
    return box[0] <= iy <= box[1] and box[2] <= ix <= box[3]


_EAGER = np.array([1, 0, 1, 0], np.int64)  # an empty read set: march to the end


class Work:
    """The kernel's work arrays for one grid, kept between calls, with the paused march
    of the lazy mode (`hn` heap entries, `nu` nodes flagged in `paused`)."""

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
        self.paused = np.zeros(n, np.uint8)  # 1: open in the paused march
        self.hn = 0
        self.nu = 0

    def clear_paused(self) -> None:
        """Forget the paused march (before a march afresh)."""
        if self.hn or self.nu:
            self.st[self.paused != 0] = 0
            self.paused[:] = 0
            self.pos[:] = -1
            self.hn = self.nu = 0

    def copy(self) -> Work:
        """An independent copy of the state a march reads (not the finish's arrays)."""
        w = object.__new__(Work)
        for k, v in vars(self).items():
            setattr(w, k, v.copy() if isinstance(v, np.ndarray) else v)
        return w


def remarch(T, blocked, new, ny, nx, h, order2, work: Work | None = None,
            tol: float = STOP_TOL, box: np.ndarray | None = None):
    """Update T in place after `new` nodes became blocked; returns how many nodes were
    marched again (-1: the heap ran full, march afresh) and how many changed (the first
    of `work.touched`). With a read set `box` (iy0, iy1, ix0, ix1) the march pauses as
    soon as it is final there (`remarch_work`), the paused march kept in `work`."""
    work = work or Work(ny * nx)
    if box is None and work.nu:
        raise ValueError("remarch: a paused march goes on only with a read set (box)")
    marched, nc, work.hn, work.nu = remarch_work(
        T, blocked, np.asarray(new, np.int64), ny, nx, float(h), bool(order2), work.st,
        work.told, work.tent, work.touched, work.hk, work.hp, work.pos, tol,
        _EAGER if box is None else np.asarray(box, np.int64), work.hn, work.paused, work.nu)
    return marched, nc
