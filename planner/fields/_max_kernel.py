"""The exact max(d) of a growing obstacle map without a distance transform per scan
(numba, `cache=True`); `fields/incremental.py` keeps its state (`MaxDistance`).

max(d) is the largest distance (m) from a node to the nearest blocked node, scipy's
`distance_transform_edt` maximum: the paper's band d_clip = alpha_clip max(d) needs it
exactly (d_clip, and so every h, must be the full recompute's to the bit). Per node,
`ub` holds the distance to one blocked node (so ub >= the node's exact distance), and
`seen` how many of the nodes blocked since the last transform (`lag`, in order) ub
already accounts for, so the exact distance is

    d(n) = min(ub[n], min over lag[seen[n]:] of |n - lag node|)

which holds after the transform (ub = d, seen = 0) and stays true when a check lowers
ub[n] to that minimum and sets seen[n] to the lag's length. A max-heap on ub finds the
maximum: while the top's ub exceeds the lower bound it is checked; if its check leaves
ub unchanged, ub = d there and no node can beat it (every d <= its ub <= the top's);
otherwise its ub is lowered and the heap re-ordered. Each check only lowers a bound,
so the result is the exact maximum however stale the bounds are; what staleness costs
is checks. A scan's new nodes change the distance over half of a 1,001 x 1,001 coast
(530,000 nodes a scan), so the bounds are not propagated eagerly (a brushfire would
touch all of those): the heap checks only the few nodes near the top. Distances are
sqrt((dy res)^2 + (dx res)^2) as scipy computes them, so the maximum is scipy's value.
"""

from __future__ import annotations

import math

from numba import njit

from planner.fields._heap import sift_down


@njit(cache=True)
def build(ub, hk, hp, pos):
    """The max-heap (keys -ub, node payloads) over every node, bottom-up."""
    n = ub.size
    for k in range(n):
        hk[k] = -ub[k]
        hp[k] = k
        pos[k] = k
    for i in range(n // 2 - 1, -1, -1):
        sift_down(hk, hp, pos, n, i, hk[i], hp[i])


@njit(cache=True)
def lower_max(ub, seen, hk, hp, pos, lag_y, lag_x, lag_n, nx, res, lower, budget):
    """The exact max(d) and a node attaining it, or (lower, -1) when no node exceeds
    `lower` (a value attained at a known node); (-1.0, -1) when the checks would scan
    more than `budget` lag nodes (the caller then takes a fresh transform). Lowers the
    bounds it checks (see the module docstring)."""
    n = ub.size
    work = 0
    best_at = -1
    while True:
        k = hp[0]
        u = -hk[0]
        if u <= lower:
            return lower, best_at
        first = seen[k]
        ky = k // nx
        kx = k - ky * nx
        near = math.inf  # the least squared distance to the lag nodes scanned
        cut = lower * lower * (1 + 1e-12)  # squared, generous: sqrt decides
        stop = False
        for j in range(lag_n - 1, first - 1, -1):  # newest first: nearest the maximum
            dy = (ky - lag_y[j]) * res
            dx = (kx - lag_x[j]) * res
            s = dy * dy + dx * dx
            if s < near:
                near = s
                if s <= cut and math.sqrt(s) <= lower:  # k cannot beat `lower`
                    work += lag_n - j
                    stop = True
                    break
        e = min(u, math.sqrt(near))
        if not stop:
            work += lag_n - first
            seen[k] = lag_n
            if e >= u:  # no node blocked since reaches nearer: ub is exact here
                return u, k
            lower, best_at = e, k  # exact, and above `lower`
        if work > budget:
            return -1.0, -1
        ub[k] = e  # a distance to a blocked node all the same: still a bound
        sift_down(hk, hp, pos, n, 0, -e, k)


@njit(cache=True)
def nearest(top_at, nx, res, new):
    """The distance (m) from node `top_at` to the nearest of the nodes `new` (flat)."""
    py = top_at // nx
    px = top_at - py * nx
    best = math.inf
    for i in range(new.size):
        iy = new[i] // nx
        dy = (iy - py) * res
        dx = (new[i] - iy * nx - px) * res
        s = dy * dy + dx * dx
        if s < best:
            best = s
    return math.sqrt(best)

