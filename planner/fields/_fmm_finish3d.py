"""The finish of a 3D arrival time (numba, `cache=True`): what `finish_arrival` does in
2D (planner/fields/arrival_time.py), one definition for the whole map (`finish_all`)
and for the nodes a re-march changed (`finish_changed`, the same values there).

At a node the finish writes: inside the goal's seed ball the exact distance to the goal
(phi + r0); where the march reached, T + r0; at a blocked node within `cells` face-steps
of a reached one the continuation into the obstacle: of the reached nodes q at the
least step distance n from it, the largest T[q] + r0 + |dz| dz_ + (|dy| + |dx|) res (the
metric length of the steps; the 2D continuation's "largest neighbour plus one cell a
step" when the spacings are equal), so every continued value lies above the water next
to it and a look-up never descends through an obstacle; the unreachable value elsewhere.
The finish at a node reads only nodes within `cells` steps, so after a re-march only
the changed nodes and the blocked nodes within `cells` of them change.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.fields._fmm_finish import changed_max, finite_max, newly_blocked

__all__ = ["ball", "changed_max", "finite_max", "newly_blocked", "mark_near", "finish_all",
           "finish_changed"]


@njit(cache=True, inline="always")
def _reached(T, blocked, phi, q, r0):
    """The finished value of a reached node q, or -inf when q is not reached."""
    if phi[q] < 0 and not blocked[q]:
        return phi[q] + r0
    if T[q] < math.inf:
        return T[q] + r0
    return -math.inf


@njit(cache=True, nogil=True)
def _continued(T, blocked, phi, k, nz, ny, nx, dz, res, r0, cells):
    s = ny * nx
    iz = k // s
    rem = k - iz * s
    iy = rem // nx
    ix = rem - iy * nx
    for n in range(1, cells + 1):
        best = -math.inf
        for ddz in range(-n, n + 1):
            z = iz + ddz
            if z < 0 or z >= nz:
                continue
            m = n - abs(ddz)
            for ddy in range(-m, m + 1):
                y = iy + ddy
                if y < 0 or y >= ny:
                    continue
                w = m - abs(ddy)
                for x in (ix - w, ix + w):
                    if x < 0 or x >= nx:
                        continue
                    v = _reached(T, blocked, phi, z * s + y * nx + x, r0)
                    if v > -math.inf:
                        v += abs(ddz) * dz + (abs(ddy) + abs(x - ix)) * res
                        best = max(best, v)
                    if w == 0:
                        break
        if best > -math.inf:
            return best
    return math.inf


@njit(cache=True, inline="always")
def _value(T, blocked, phi, q, nz, ny, nx, dz, res, r0, cells, unreach):
    v = _reached(T, blocked, phi, q, r0)
    if v > -math.inf:
        return v
    if blocked[q]:
        c = _continued(T, blocked, phi, q, nz, ny, nx, dz, res, r0, cells)
        return c if c < math.inf else unreach
    return unreach


@njit(cache=True, nogil=True)
def finish_all(T, blocked, phi, nz, ny, nx, dz, res, r0, cells, unreach, out):
    """The finished map of the bare times T (flat, +inf where not reached) into `out`."""
    for q in range(T.size):
        out[q] = _value(T, blocked, phi, q, nz, ny, nx, dz, res, r0, cells, unreach)


@njit(cache=True, nogil=True)
def mark_near(nodes, nz, ny, nx, cells, near):
    """Set `near` (uint8, flat) at every node within `cells` face-steps of `nodes`."""
    s = ny * nx
    for k in nodes:
        iz = k // s
        rem = k - iz * s
        iy = rem // nx
        ix = rem - iy * nx
        for ddz in range(max(-cells, -iz), min(cells, nz - 1 - iz) + 1):
            m = cells - abs(ddz)
            for ddy in range(max(-m, -iy), min(m, ny - 1 - iy) + 1):
                w = m - abs(ddy)
                row = (iz + ddz) * s + (iy + ddy) * nx
                for x in range(max(ix - w, 0), min(ix + w + 1, nx)):
                    near[row + x] = 1


def ball(ny: int, nx: int, cells: int, dz: float, res: float) -> tuple:
    """The face-step ball of radius `cells` around a node far from the grid's border,
    shell by shell: (flat offsets, each shell's first entry (cells + 2,), each offset's
    metric |dz| dz_ + (|dy| + |dx|) res, as `_continued` sums it)."""
    off, start, metric = [], [0], []
    for n in range(cells + 1):
        for ddz in range(-n, n + 1):
            m = n - abs(ddz)
            for ddy in range(-m, m + 1):
                w = m - abs(ddy)
                for ddx in sorted({-w, w}):
                    off.append(ddz * ny * nx + ddy * nx + ddx)
                    metric.append(abs(ddz) * dz + (abs(ddy) + abs(ddx)) * res)
        start.append(len(off))
    return (np.array(off, np.int64), np.array(start, np.int64), np.array(metric, np.float64))


@njit(cache=True, nogil=True, inline="always")
def _interior(k, nz, ny, nx, cells):
    s = ny * nx
    iz = k // s
    rem = k - iz * s
    iy = rem // nx
    ix = rem - iy * nx
    return (cells <= iz < nz - cells and cells <= iy < ny - cells
            and cells <= ix < nx - cells)


@njit(cache=True, nogil=True)
def _value_fast(T, blocked, phi, q, r0, cells, unreach, off, start, metric):
    """`_value` at a node `cells` or more from the grid's border, by the ball's offsets."""
    v = _reached(T, blocked, phi, q, r0)
    if v > -math.inf:
        return v
    if not blocked[q]:
        return unreach
    for n in range(1, cells + 1):
        best = -math.inf
        for i in range(start[n], start[n + 1]):
            u = _reached(T, blocked, phi, q + off[i], r0)
            if u > -math.inf:
                best = max(best, u + metric[i])
        if best > -math.inf:
            return best
    return unreach


@njit(cache=True, nogil=True)
def finish_changed(T, blocked, phi, changed, nz, ny, nx, dz, res, r0, cells, out,
                   old_unreach, unreach, near, mark, todo, off, start, metric):
    """`finish_all`'s values written into `out` (the previous finish, its unreachable
    value `old_unreach`) at the `changed` nodes and the unreached blocked nodes within
    `cells` of them (`_fmm_finish.finish_changed`'s contract in 3D)."""
    if old_unreach != unreach:
        for i in range(out.size):
            if out[i] == old_unreach:
                out[i] = unreach
    s = ny * nx
    nd = 0
    for i in range(changed.size):
        k = changed[i]
        if near[k] == 0:
            if mark[k] == 0:
                mark[k] = 1
                todo[nd] = k
                nd += 1
            continue
        if _interior(k, nz, ny, nx, cells):  # the ball's offsets, no border test
            for i in range(off.size):
                q = k + off[i]
                if mark[q] == 0 and (q == k or (blocked[q] and T[q] == math.inf)):
                    mark[q] = 1
                    todo[nd] = q
                    nd += 1
            continue
        iz = k // s
        rem = k - iz * s
        iy = rem // nx
        ix = rem - iy * nx
        for ddz in range(max(-cells, -iz), min(cells, nz - 1 - iz) + 1):
            m = cells - abs(ddz)
            for ddy in range(max(-m, -iy), min(m, ny - 1 - iy) + 1):
                w = m - abs(ddy)
                row = (iz + ddz) * s + (iy + ddy) * nx
                for x in range(max(ix - w, 0), min(ix + w + 1, nx)):
                    q = row + x
                    if mark[q] == 0 and (q == k or (blocked[q] and T[q] == math.inf)):
                        mark[q] = 1
                        todo[nd] = q
                        nd += 1
    for i in range(nd):
        q = todo[i]
        mark[q] = 0
        if _interior(q, nz, ny, nx, cells):
            out[q] = _value_fast(T, blocked, phi, q, r0, cells, unreach, off, start, metric)
        else:
            out[q] = _value(T, blocked, phi, q, nz, ny, nx, dz, res, r0, cells, unreach)
