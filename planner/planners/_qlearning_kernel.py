"""Q-learning's training loop in one compiled call (numba, `cache=True`; plain Python, the
same numbers, without numba): epsilon-greedy episodes on a transition table, a greedy
check every `check_every` episodes, early stop after `patience` equal successful checks.

The random numbers come from xorshift32 (Marsaglia 2003) kept in an int64 below 2^32, so
the compiled and the Python loop draw the same sequence from the same seed: an
exploration draw is `x / 2^32 < epsilon`, a random action the top three bits of x.
"""

from __future__ import annotations

import numpy as np

MASK = 0xFFFFFFFF


def _jit(f):
    try:
        from numba import njit
    except ImportError:  # pragma: no cover (numba is a dependency)
        return f
    return njit(cache=True)(f)


@_jit
def _xorshift(x):  # pragma: no cover (compiled)
    x ^= (x << 13) & 0xFFFFFFFF
    x ^= x >> 17
    x ^= (x << 5) & 0xFFFFFFFF
    return x & 0xFFFFFFFF


@_jit
def greedy_length(Q, nxt, start, goal, seen, stamp):  # pragma: no cover (compiled)
    """Moves of the greedy path from start to goal, -1 when it revisits a node. `seen`
    (int64, one per node) holds the stamp of the nodes visited by this check."""
    s = start
    n = 0
    seen[s] = stamp
    while s != goal:
        b = 8 * s
        a = 0
        for k in range(1, 8):
            if Q[b + k] > Q[b + a]:
                a = k
        s = nxt[b + a]
        if seen[s] == stamp:
            return -1
        seen[s] = stamp
        n += 1
    return n


@_jit
def train(Q, nxt, rew, start, goal, episodes, max_steps, alpha, gamma, eps0, eps1,
          check_every, patience, seed):  # pragma: no cover (compiled)
    """Train Q in place; returns (episodes run, updates, last greedy length or -1)."""
    x = ((seed & 0xFFFFFFFF) ^ 0x9E3779B9) & 0xFFFFFFFF
    if x == 0:
        x = 1
    seen = np.zeros(Q.size // 8, np.int64)
    updates = 0
    last = -2
    same = 0
    length = -1
    ep = 0
    for ep in range(1, episodes + 1):
        frac = (ep - 1) / max(episodes - 1, 1)
        eps = eps0 + (eps1 - eps0) * frac
        s = start
        for _ in range(max_steps):
            if s == goal:
                break
            b = 8 * s
            x = _xorshift(x)
            if x / 4294967296.0 < eps:
                x = _xorshift(x)
                a = x >> 29
            else:
                a = 0
                for k in range(1, 8):
                    if Q[b + k] > Q[b + a]:
                        a = k
            j = nxt[b + a]
            target = rew[b + a]
            if j != goal:
                best = Q[8 * j]
                for k in range(1, 8):
                    if Q[8 * j + k] > best:
                        best = Q[8 * j + k]
                target += gamma * best
            Q[b + a] += alpha * (target - Q[b + a])
            updates += 1
            s = j
        if ep % check_every == 0:
            length = greedy_length(Q, nxt, start, goal, seen, ep)
            if length >= 0 and length == last:
                same += 1
            else:
                same = 0
            last = length
            if same >= patience:
                break
    return ep, updates, length


def transitions(free: np.ndarray, k: int, cell: float, goal: tuple[int, int],
                discount: float, wall_penalty: float, moves) -> tuple[np.ndarray, np.ndarray,
                                                                      np.ndarray]:
    """The coarse grid (every k-th field node) and its transition table: per node and
    move the next node and the reward. A coarse node is free when its own field node is;
    a move when every field node along it is free and, on a diagonal, both field nodes
    beside each diagonal field step (no corner cutting): the moves are field-grid paths,
    so the known obstacles are not grown. Reward: minus the move's length plus the
    potential shaping discount phi(s') - phi(s), phi = -distance to the goal; a blocked
    move stays, minus `wall_penalty`."""
    fy, fx = free.shape
    ny, nx = (fy + k - 1) // k, (fx + k - 1) // k
    cy, cx = np.mgrid[0:ny, 0:nx]
    node_free = free[k * cy, k * cx]
    gy, gx = goal
    phi = -cell * np.hypot(cy - gy, cx - gx)

    def field_free(iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        ok = (iy >= 0) & (iy < fy) & (ix >= 0) & (ix < fx)
        out = np.zeros(iy.shape, bool)
        out[ok] = free[iy[ok], ix[ok]]
        return out

    idx = cy * nx + cx
    nxt = np.empty((ny, nx, 8), np.int64)
    rew = np.empty((ny, nx, 8))
    for a, (diy, dix, step) in enumerate(moves):
        ty, tx = cy + diy, cx + dix
        ok = node_free & (ty >= 0) & (ty < ny) & (tx >= 0) & (tx < nx)
        for t in range(k + 1):
            ok &= field_free(k * cy + t * diy, k * cx + t * dix)
            if diy and dix and t < k:
                ok &= field_free(k * cy + t * diy, k * cx + (t + 1) * dix)
                ok &= field_free(k * cy + (t + 1) * diy, k * cx + t * dix)
        tyc, txc = np.clip(ty, 0, ny - 1), np.clip(tx, 0, nx - 1)
        nxt[..., a] = np.where(ok, tyc * nx + txc, idx)
        rew[..., a] = np.where(ok, -step * cell + discount * phi[tyc, txc] - phi,
                               -wall_penalty + (discount - 1.0) * phi)
    return node_free, nxt.ravel(), rew.ravel()
