"""QL: tabular Q-learning on the grid (paper section 6, method page section 5), a greedy
path after training, followed at u_max.

States are the nodes of a coarser grid (`cell` metres, a multiple of the field grid,
every k-th field node). The known obstacles are not grown: a coarse node is free when
its own field node is, and a move is allowed when every field node along it is free
and, on a diagonal, both field nodes beside each diagonal field step (no corner
cutting), so every path is a path of the field grid, as A*'s. Actions are the 8 moves;
a blocked move leaves the agent in place. (Until round 6 a coarse node was blocked when
any blocked field node lay within half a coarse cell: the obstacles grew by half a cell,
and the coastal path kept 1 m where the paper's Q-learning keeps 0 m.)

Reward per move: minus its length in metres, minus `wall_penalty` for a blocked move,
plus the potential-based shaping `discount * phi(s') - phi(s)` with `phi = -distance to
the goal` (Ng, Harada & Russell 1999: it speeds learning and leaves the optimal policy
unchanged). Q starts at 0, above every value (all rewards are <= 0). Reaching the goal
node ends the episode. Episodes start at the start node, epsilon-greedy with epsilon
decaying linearly from `epsilon` (1: the first episodes explore at random) to
`epsilon_min`; at most `episodes` episodes of at most `max_episode_steps` moves.
Training stops early once the greedy path has reached the goal with the same length for
`patience` checks (every `check_every` episodes). The loop is compiled
(planner/planners/_qlearning_kernel.py, xorshift32 random numbers), seeded by
`simulation.seed` and the plan's number: the same seed gives the same path.
"""

from __future__ import annotations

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
    epsilon: Annotated[float, param(
        "Initial exploration rate: 1, every first move random (with 0.3 no episode of 4000 "
        "moves ever reached the coastal goal in 3000 episodes).", ge=0.0, le=1.0)] = 1.0
    epsilon_min: Annotated[float, param(
        "Final exploration rate (at most `epsilon`), reached linearly at the last episode.",
        ge=0.0, le=1.0)] = 0.05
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


def greedy_path(Q: np.ndarray, nxt: np.ndarray, start: int, goal: int) -> list[int] | None:
    """The greedy path from start (node indices), or None if it revisits a node."""
    seen, s, out = {start}, start, [start]
    while s != goal:
        row = Q[8 * s:8 * s + 8]
        j = int(nxt[8 * s + int(np.argmax(row))])  # the first best, as the kernel's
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
        self.seed = int(world.seed)

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out["episodes"] = sum(t["episodes"] for t in self.training)
        out["updates"] = sum(t["updates"] for t in self.training)
        out["train_s"] = round(sum(t["train_s"] for t in self.training), 3)
        return out

    def plan(self, known: KnownMap, x: float, y: float) -> np.ndarray | None:
        from planner.planners._qlearning_kernel import train, transitions

        p, g = self.params, self.grid
        k = max(1, int(round(p.cell / g.res)))
        cell = k * g.res
        free = ~known.occ
        ny, nx = (g.shape[0] + k - 1) // k, (g.shape[1] + k - 1) // k
        gl = self._node(free, k, *self.world.goal, ny, nx)
        s = self._node(free, k, x, y, ny, nx)
        if s is None or gl is None:
            return None
        t0 = time.perf_counter()
        _, nxt, rew = transitions(free, k, cell, gl, p.discount, p.wall_penalty, MOVES)
        Q = np.zeros(nxt.size)
        start, goal = s[0] * nx + s[1], gl[0] * nx + gl[1]
        # one stream per plan: the seed, then the plan's number
        ep, updates, _ = train(Q, nxt, rew, start, goal, p.episodes, p.max_episode_steps,
                               p.alpha, p.discount, p.epsilon, p.epsilon_min, p.check_every,
                               p.patience, self.seed + 7919 * len(self.training))
        path = greedy_path(Q, nxt, start, goal)
        self.training.append({"episodes": int(ep), "updates": int(updates),
                              "train_s": time.perf_counter() - t0, "reached": path is not None})
        if path is None:
            return None
        xy = np.column_stack([g.x0 + cell * (np.asarray(path) % nx),
                              g.y0 + cell * (np.asarray(path) // nx)])
        self.raw_length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        return np.vstack([xy, [self.world.goal]])

    def _node(self, free: np.ndarray, k: int, px: float, py: float, ny: int, nx: int
              ) -> tuple[int, int] | None:
        """The free coarse node nearest to (px, py) within one coarse cell whose straight
        line to the point crosses free field cells only (None: none)."""
        from planner.planners.geometric import line_of_sight

        g = self.grid
        cell = k * g.res
        fy, fx = (py - g.y0) / cell, (px - g.x0) / cell
        cands = [(iy, ix) for iy in range(int(np.floor(fy)) - 1, int(np.ceil(fy)) + 2)
                 for ix in range(int(np.floor(fx)) - 1, int(np.ceil(fx)) + 2)
                 if 0 <= iy < ny and 0 <= ix < nx and free[k * iy, k * ix]]
        cands.sort(key=lambda n: ((n[0] - fy) ** 2 + (n[1] - fx) ** 2, n))
        for iy, ix in cands:
            q = np.array([g.x0 + cell * ix, g.y0 + cell * iy])
            if line_of_sight(~free, g, np.array([px, py]), q) or np.hypot(*(q - (px, py))) < 1e-9:
                return iy, ix
        return None
