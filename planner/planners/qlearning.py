"""QL: tabular Q-learning on the grid (paper section 6, method page section 5), a greedy
path after training, followed at u_max.

States are the nodes of a coarser grid (`cell` metres, a multiple of the field grid);
a coarse node is blocked when any known blocked field node lies within half a coarse
cell of it, so every move between free coarse nodes crosses free field nodes. Actions
are the 8 moves (no corner cutting); a blocked move leaves the agent in place.

Reward per move: minus its length in metres, minus `wall_penalty` for a blocked move,
plus the potential-based shaping `discount * phi(s') - phi(s)` with `phi = -distance to
the goal` (Ng, Harada & Russell 1999: it speeds learning and leaves the optimal policy
unchanged). Reaching the goal node ends the episode. Episodes start at the start node,
epsilon-greedy with epsilon decaying linearly from `epsilon` to `epsilon_min`; at most
`episodes` episodes of at most `max_episode_steps` moves. Training stops early once
the greedy path has reached the goal with the same length for `patience` checks (every
`check_every` episodes). Seeded by `simulation.seed`: the same seed gives the same path.
"""

from __future__ import annotations

import math
import random
import time
from typing import Annotated, Any

import numpy as np

from planner.planners.base import param, register, typed_params
from planner.planners.geometric import MOVES, GeometricPlanner, PathParams
from planner.sensing.sonar import KnownMap


@typed_params
class QLearningParams(PathParams):
    """Parameters of tabular Q-learning (and the shared path-following ones)."""

    cell: Annotated[float, param(
        "Q-grid cell size (rounded to a multiple of the field resolution).",
        "m", gt=0.0, le=20.0)] = 1.0
    episodes: Annotated[int, param("Cap on training episodes per plan.", ge=1, le=200_000)] = 3000
    max_episode_steps: Annotated[int, param("Cap on moves per episode.", ge=1, le=1_000_000)] = 4000
    alpha: Annotated[float, param("Learning rate.", gt=0.0, le=1.0)] = 0.5
    discount: Annotated[float, param("Discount factor.", gt=0.0, le=1.0)] = 0.99
    epsilon: Annotated[float, param("Initial exploration rate.", ge=0.0, le=1.0)] = 0.3
    epsilon_min: Annotated[float, param(
        "Final exploration rate (at most `epsilon`).", ge=0.0, le=1.0)] = 0.02
    wall_penalty: Annotated[float, param(
        "Extra cost of a move into an obstacle or off the map.", ge=0.0)] = 5.0
    check_every: Annotated[int, param(
        "Episodes between greedy-path checks.", ge=1, le=100_000)] = 50
    patience: Annotated[int, param(
        "Stop after this many checks with the same successful greedy path length.",
        ge=1, le=1000)] = 4
    smooth: Annotated[bool, param(
        "Line-of-sight smoothing of the greedy path (off: the paper's raw grid path).")] = False

    def __post_init__(self) -> None:  # a check across fields
        if self.epsilon_min > self.epsilon:
            raise ValueError(f"planner.params.epsilon_min: must be <= epsilon ({self.epsilon})")


def coarse_blocked(occ: np.ndarray, k: int) -> np.ndarray:
    """Blocked coarse nodes (stride k): any blocked field node within ceil(k/2) nodes."""
    h = (k + 1) // 2
    from scipy import ndimage  # imported on first use: startup time

    grown = ndimage.maximum_filter(occ.astype(np.uint8), size=2 * h + 1, mode="nearest") > 0
    return grown[::k, ::k] if k > 1 else occ.copy()


class QTable:
    """Tabular Q-learning on a grid graph; plain Python lists for speed in the loop."""

    def __init__(self, blocked: np.ndarray, goal: tuple[int, int], cell: float,
                 p: QLearningParams, rng: random.Random):
        self.ny, self.nx = blocked.shape
        self.blocked = blocked
        self.goal = goal[0] * self.nx + goal[1]
        self.p, self.rng, self.cell = p, rng, cell
        n = self.ny * self.nx
        self.Q = [0.0] * (n * 8)
        gy, gx = goal
        self.phi = [-cell * math.hypot(i // self.nx - gy, i % self.nx - gx) for i in range(n)]
        self.nxt = self._transitions()
        self.updates = 0

    def _transitions(self) -> list[tuple[int, float]]:
        free = (~self.blocked).ravel().tolist()
        out = []
        for i in range(self.ny * self.nx):
            iy, ix = divmod(i, self.nx)
            for diy, dix, step in MOVES:
                jy, jx = iy + diy, ix + dix
                ok = 0 <= jy < self.ny and 0 <= jx < self.nx and free[jy * self.nx + jx]
                if ok and diy and dix:
                    ok = free[iy * self.nx + jx] and free[jy * self.nx + ix]
                if ok:
                    j = jy * self.nx + jx
                    r = -step * self.cell + self.p.discount * self.phi[j] - self.phi[i]
                    out.append((j, r))
                else:
                    out.append((i, -self.p.wall_penalty + (self.p.discount - 1) * self.phi[i]))
        return out

    def episode(self, start: int, epsilon: float) -> None:
        Q, nxt, rng, goal = self.Q, self.nxt, self.rng, self.goal
        a_lr, gam = self.p.alpha, self.p.discount
        s = start
        for _ in range(self.p.max_episode_steps):
            if s == goal:
                break
            base = 8 * s
            row = Q[base:base + 8]
            if rng.random() < epsilon:
                a = rng.randrange(8)
            else:
                best = max(row)
                a = row.index(best)
            j, r = nxt[base + a]
            target = r if j == goal else r + gam * max(Q[8 * j:8 * j + 8])
            Q[base + a] += a_lr * (target - Q[base + a])
            self.updates += 1
            s = j

    def greedy(self, start: int) -> list[int] | None:
        """The greedy path from start (node indices), or None if it loops or stalls."""
        seen, s, out = {start}, start, [start]
        while s != self.goal:
            row = self.Q[8 * s:8 * s + 8]
            j, _ = self.nxt[8 * s + row.index(max(row))]
            if j in seen:
                return None
            seen.add(j)
            out.append(j)
            s = j
        return out


@register
class QLearningPlanner(GeometricPlanner):
    """Tabular Q-learning, retrained when the sonar blocks the rest of the path."""

    name = "qlearning"
    Params = QLearningParams

    def __init__(self, params: QLearningParams, world) -> None:
        super().__init__(params, world)
        self.training: list[dict[str, Any]] = []
        self.rng = random.Random(world.seed)

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out["episodes"] = sum(t["episodes"] for t in self.training)
        out["updates"] = sum(t["updates"] for t in self.training)
        out["train_s"] = round(sum(t["train_s"] for t in self.training), 3)
        return out

    def plan(self, known: KnownMap, x: float, y: float) -> np.ndarray | None:
        p, g = self.params, self.grid
        k = max(1, int(round(p.cell / g.res)))
        cell = k * g.res
        blocked = coarse_blocked(known.occ, k)
        ny, nx = blocked.shape

        def node(px: float, py: float) -> tuple[int, int]:
            return (int(np.clip(round((py - g.y0) / cell), 0, ny - 1)),
                    int(np.clip(round((px - g.x0) / cell), 0, nx - 1)))

        s, gl = node(x, y), node(*self.world.goal)
        if blocked[s] or blocked[gl]:
            return None
        t0 = time.perf_counter()
        q = QTable(blocked, gl, cell, p, self.rng)
        start = s[0] * nx + s[1]
        last, same, path, ep = None, 0, None, 0
        for ep in range(1, p.episodes + 1):
            frac = (ep - 1) / max(p.episodes - 1, 1)
            q.episode(start, p.epsilon + (p.epsilon_min - p.epsilon) * frac)
            if ep % p.check_every == 0:
                path = q.greedy(start)
                length = None if path is None else len(path)
                same = same + 1 if (length is not None and length == last) else 0
                last = length
                if same >= p.patience:
                    break
        path = q.greedy(start)
        self.training.append({"episodes": ep, "updates": q.updates,
                              "train_s": time.perf_counter() - t0, "reached": path is not None})
        if path is None:
            return None
        xy = np.column_stack([g.x0 + cell * (np.asarray(path) % nx),
                              g.y0 + cell * (np.asarray(path) // nx)])
        self.raw_length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        return np.vstack([xy, [self.world.goal]])
