"""The finish of the re-marched arrival time and the bookkeeping around the re-march
(numba, `cache=True`): `finish_changed` writes `finish_arrival`'s values (arrival_time.py)
at the changed nodes and at the obstacle nodes within EXTEND_CELLS of them, equal to the
whole-map finish to the bit; `changed_max`, `finite_max` (the largest bare time, behind
the unreachable value), `mark_near`, `newly_blocked`. The re-march itself is
`_fmm_kernel.py`.
"""

from __future__ import annotations

import math

from numba import njit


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
