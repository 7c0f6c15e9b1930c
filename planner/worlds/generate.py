"""Seeded random worlds beyond the paper's four, so comparisons are statistics, not
anecdotes: cluttered islands, walls with gaps of a given width, a maze, and movers crossing the
route.

Each generator is a pure function of its seed and options and returns a validated
`Scenario` with a start-to-goal path on the scenario's own field grid (checked with
A* on the rasterised true obstacles; islands and channels are redrawn, at most
`MAX_ATTEMPTS` times, until one exists; a maze is connected by construction).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from planner.contract.scenario import Scenario, parse_scenario
from planner.sim.bounds import GENERATOR_KINDS as KINDS  # named there for the CLI's help

NOMINAL_SPEED = 2.0  # m/s: the MPC's u_max, the speed of a vehicle that ignores the movers
MAX_ATTEMPTS = 50


class GenerateError(ValueError):
    """Bad generator options, or no solvable world within MAX_ATTEMPTS."""


def _base(kind: str, seed: int, size: float, resolution: float, sensing: str,
          start: tuple[float, float], goal: tuple[float, float], obstacles: list,
          extra: dict[str, Any]) -> Scenario:
    heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
    return parse_scenario({
        "format": 1, "name": f"{kind}-{seed}",
        "description": f"Generated '{kind}' world, seed {seed} ({extra}).",
        "map": {"width": size, "height": size, "resolution": resolution},
        "start": {"x": start[0], "y": start[1], "heading": round(heading, 4)},
        "goal": {"x": goal[0], "y": goal[1], "tolerance": 1.0},
        "obstacles": obstacles,
        "sensing": {"mode": sensing, "sonar_range": 30.0},
        "planner": {"name": "mpc-fmcbf", "params": {}},
        "simulation": {"dt": 0.01, "max_time": round(8.0 * size, 1), "seed": seed},
        "metadata": {"generator": kind, "seed": seed, **extra},
    })


def has_path(scenario: Scenario) -> bool:
    """True if A* finds a path between start and goal on the rasterised true map."""
    from planner.planners.astar import astar
    from planner.planners.geometric import nearest_free
    from planner.sim.simulation import World

    w = World.build(scenario)
    occ = w.raster.occ
    a = nearest_free(occ, w.grid, scenario.start.x, scenario.start.y)
    b = nearest_free(occ, w.grid, scenario.goal.x, scenario.goal.y)
    return a is not None and b is not None and astar(occ, a, b) is not None


def islands(seed: int, size: float = 60.0, resolution: float = 0.5, sensing: str = "global",
            count: int | None = None, **_: Any) -> Scenario:
    """Cluttered islands: random circles and convex polygons (hulls of 5-8 points) of
    1.5-5 m radius, kept 4 m clear of the start (lower left) and goal (upper right)."""
    rng = np.random.default_rng([seed, 1])
    start, goal = (0.08 * size, 0.08 * size), (0.92 * size, 0.92 * size)
    n = count if count is not None else int(round(0.006 * size * size))
    for attempt in range(MAX_ATTEMPTS):
        obstacles = []
        while len(obstacles) < n:
            c = rng.uniform(0.05 * size, 0.95 * size, 2)
            r = float(rng.uniform(1.5, 5.0))
            if min(math.dist(c, start), math.dist(c, goal)) < r + 4.0:
                continue
            if rng.random() < 0.5:
                obstacles.append({"kind": "circle", "center": [round(c[0], 3), round(c[1], 3)],
                                  "radius": round(r, 3)})
            else:
                k = int(rng.integers(5, 9))
                ang = np.sort(rng.uniform(0, 2 * math.pi, k))
                rad = r * rng.uniform(0.6, 1.0, k)
                raw = [(c[0] + a * math.cos(t), c[1] + a * math.sin(t))
                       for t, a in zip(ang, rad, strict=True)]
                hull = Polygon(raw).convex_hull  # convex, so always a simple polygon
                pts = [[round(x, 3), round(y, 3)] for x, y in hull.exterior.coords[:-1]]
                if len(pts) < 3 or not Polygon(pts).is_valid or Polygon(pts).area < 0.5:
                    continue
                obstacles.append({"kind": "polygon", "points": pts})
        sc = _base("islands", seed, size, resolution, sensing, start, goal, obstacles,
                   {"count": n, "attempt": attempt})
        if has_path(sc):
            return sc
    raise GenerateError(f"islands: no solvable world in {MAX_ATTEMPTS} attempts")


def channels(seed: int, size: float = 60.0, resolution: float = 0.5, sensing: str = "global",
             gap: float = 3.0, walls: int | None = None, thickness: float = 1.5,
             **_: Any) -> Scenario:
    """Walls across the map, each with one gap `gap` metres wide at a random place."""
    if not 0 < gap < size / 2:
        raise GenerateError(f"--gap: must be in (0, {size / 2}) m, got {gap}")
    rng = np.random.default_rng([seed, 2])
    n = walls if walls is not None else max(1, int(size // 20))
    start, goal = (0.5 * size, 0.05 * size), (0.5 * size, 0.95 * size)
    for attempt in range(MAX_ATTEMPTS):
        obstacles = []
        for k in range(n):
            y = (k + 1) * size / (n + 1)
            x0 = float(rng.uniform(0.1 * size, 0.9 * size - gap))
            for a, b in ((0.0, x0), (x0 + gap, size)):
                if b - a > 0.1:
                    obstacles.append({"kind": "polygon", "points": [
                        [round(a, 3), round(y, 3)], [round(b, 3), round(y, 3)],
                        [round(b, 3), round(y + thickness, 3)],
                        [round(a, 3), round(y + thickness, 3)]]})
        sc = _base("channels", seed, size, resolution, sensing, start, goal, obstacles,
                   {"gap": gap, "walls": n, "attempt": attempt})
        if has_path(sc):
            return sc
    raise GenerateError(f"channels: no path through {gap} m gaps at resolution {resolution}")


def maze(seed: int, size: float = 60.0, resolution: float = 0.5, sensing: str = "global",
         rooms: int = 7, **_: Any) -> Scenario:
    """A perfect maze (depth-first backtracker) of rooms x rooms, walls as a raster of
    (2 rooms + 1) blocks: corridors and walls are both size / (2 rooms + 1) wide."""
    if not 2 <= rooms <= 60:
        raise GenerateError(f"--rooms: must be in [2, 60], got {rooms}")
    rng = np.random.default_rng([seed, 3])
    n = 2 * rooms + 1
    cell = size / n
    grid = np.ones((n, n), bool)  # True = wall, [row from the bottom, column]
    grid[1, 1] = False
    stack, seen = [(0, 0)], {(0, 0)}
    while stack:
        i, j = stack[-1]
        nb = [(i + di, j + dj) for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0))
              if 0 <= i + di < rooms and 0 <= j + dj < rooms and (i + di, j + dj) not in seen]
        if not nb:
            stack.pop()
            continue
        a, b = nb[int(rng.integers(len(nb)))]
        grid[2 * a + 1, 2 * b + 1] = False
        grid[i + a + 1, j + b + 1] = False
        seen.add((a, b))
        stack.append((a, b))
    rows = ["".join("#" if v else "." for v in row) for row in grid[::-1]]
    start = (1.5 * cell, 1.5 * cell)
    goal = (size - 1.5 * cell, size - 1.5 * cell)
    sc = _base("maze", seed, size, resolution, sensing, start, goal,
               [{"kind": "raster", "origin": [0.0, 0.0], "cell": round(cell, 9), "rows": rows}],
               {"rooms": rooms})
    if not has_path(sc):  # a corridor narrower than the grid can resolve
        raise GenerateError(f"maze: corridors of {cell:.2f} m do not resolve at "
                            f"resolution {resolution}")
    return sc


def crossing(seed: int, size: float = 60.0, resolution: float = 0.5, sensing: str = "local",
             movers: int | None = None, count: int | None = None, **_: Any) -> Scenario:
    """Static clutter plus 2-4 moving discs timed to cross the straight start-goal route,
    each where a vehicle that ignored it would be (as in the bundled moving-obstacles).

    A vehicle on the straight route at NOMINAL_SPEED, starting from rest at 1 m/s^2, is
    at arc length s at t(s) = s / v + v / 2 (for s beyond the ramp's v^2 / 2 m). Mover k
    (radius 1.5-3 m, 0.3-0.8 m/s, crossing at 45-135 degrees to the route) is centred on
    the route at s_k at t(s_k). The clutter (circles and convex polygons of 1.5-4 m) keeps
    2 m from the route and from every mover's swept path, so the movers, not the clutter,
    decide whether the straight route is safe."""
    n_movers = movers
    if n_movers is not None and not 1 <= n_movers <= 8:
        raise GenerateError(f"--movers: must be in [1, 8], got {n_movers}")
    rng = np.random.default_rng([seed, 4])
    start, goal = (0.08 * size, 0.08 * size), (0.92 * size, 0.92 * size)
    route = LineString([start, goal])  # the straight route the movers are timed to cross
    length = route.length
    ux, uy = (goal[0] - start[0]) / length, (goal[1] - start[1]) / length
    n_static = count if count is not None else int(round(0.003 * size * size))
    v = NOMINAL_SPEED
    for attempt in range(MAX_ATTEMPTS):
        k = n_movers if n_movers is not None else int(rng.integers(2, 5))
        fractions = np.sort(rng.uniform(0.2, 0.85, k))
        if k > 1 and np.diff(fractions).min() < 0.1:  # crossings apart along the route
            continue
        obstacles, swept, timing, ok = [], [], [], True
        for f in fractions:
            rad = float(rng.uniform(1.5, 3.0))
            speed = float(rng.uniform(0.3, 0.8))
            angle = math.atan2(uy, ux) + rng.choice([-1, 1]) * rng.uniform(math.pi / 4,
                                                                           3 * math.pi / 4)
            vx, vy = speed * math.cos(angle), speed * math.sin(angle)
            s_hit = float(f * length)
            t_hit = s_hit / v + v / 2
            hit = (start[0] + s_hit * ux, start[1] + s_hit * uy)
            c0 = (hit[0] - vx * t_hit, hit[1] - vy * t_hit)
            if not (rad <= c0[0] <= size - rad and rad <= c0[1] <= size - rad) or \
                    min(math.dist(c0, start), math.dist(c0, goal)) < rad + 3.0:
                ok = False
                break
            obstacles.append({"kind": "circle", "center": [round(c0[0], 3), round(c0[1], 3)],
                              "radius": round(rad, 3), "velocity": [round(vx, 4), round(vy, 4)]})
            swept.append(LineString([c0, (c0[0] + 2 * vx * t_hit, c0[1] + 2 * vy * t_hit)])
                         .buffer(rad))
            timing.append({"s": round(s_hit, 3), "t_hit": round(t_hit, 3)})
        if not ok:
            continue
        keep_out = route.buffer(2.0).union(swept[0].buffer(2.0))
        for sw in swept[1:]:
            keep_out = keep_out.union(sw.buffer(2.0))
        clutter, tries = [], 0
        while len(clutter) < n_static and tries < 50 * max(n_static, 1):
            tries += 1
            c = rng.uniform(0.05 * size, 0.95 * size, 2)
            r = float(rng.uniform(1.5, 4.0))
            if Point(c).buffer(r).intersects(keep_out):
                continue
            if min(math.dist(c, start), math.dist(c, goal)) < r + 4.0:
                continue
            if rng.random() < 0.5:
                clutter.append({"kind": "circle", "center": [round(c[0], 3), round(c[1], 3)],
                                "radius": round(r, 3)})
            else:
                ang = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(5, 9))))
                rr = r * rng.uniform(0.6, 1.0, len(ang))
                hull = Polygon([(c[0] + a * math.cos(t), c[1] + a * math.sin(t))
                                for t, a in zip(ang, rr, strict=True)]).convex_hull
                pts = [[round(x, 3), round(y, 3)] for x, y in hull.exterior.coords[:-1]]
                if len(pts) >= 3 and Polygon(pts).is_valid and Polygon(pts).area >= 0.5:
                    clutter.append({"kind": "polygon", "points": pts})
        sc = _base("crossing", seed, size, resolution, sensing, start, goal, clutter + obstacles,
                   {"movers": k, "clutter": len(clutter), "nominal_speed": v,
                    "crossings": timing, "attempt": attempt})
        if has_path(sc):
            return sc
    raise GenerateError(f"crossing: no valid world in {MAX_ATTEMPTS} attempts at size {size}")


GENERATORS: dict[str, Callable[..., Scenario]] = {
    "islands": islands, "channels": channels, "maze": maze, "crossing": crossing,
}


def generate(kind: str, seed: int, **options: Any) -> Scenario:
    if kind not in GENERATORS:
        raise GenerateError(f"KIND: unknown generator '{kind}' (available: {', '.join(KINDS)})")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= 2**32 - 1:
        raise GenerateError(f"--seed: must be an integer in 0..{2**32 - 1} (as "
                            f"simulation.seed), got {seed!r}")
    options = {k: v for k, v in options.items() if v is not None}
    for k in ("size", "resolution", "gap"):
        if k in options and not options[k] > 0:
            raise GenerateError(f"--{k}: must be > 0, got {options[k]}")
    if options.get("resolution", 0.5) > options.get("size", 60.0) / 8:
        raise GenerateError("--resolution: must be at most size / 8")
    return GENERATORS[kind](seed, **options)
