"""Edits of a world as pure functions `Scenario -> Scenario`, and the undo history.

Each function returns a new, validated `Scenario` (the input is never changed) or raises
`ScenarioError` naming the field, so a refused edit leaves the world as it was. Nothing
here knows about runs, threads or the web; `server.session.session.Session` applies the results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.contract.scenario import Scenario, ScenarioError, parse_scenario
from planner.world.geometry import obstacle_geometry

MAX_UNDO = 50


@dataclass(frozen=True)
class WorldLimits:
    """What one live world may cost."""

    max_grid_nodes: int = 250_000
    """Field grid nodes (a 500 x 500 grid recomputes its fields in ~0.1 s)."""
    max_obstacles: int = 500
    """Obstacles drawn or uploaded in the browser."""


def grid_nodes(sc: Scenario) -> int:
    """The nodes of the world's field grid (a 3D world's: every layer's)."""
    ny, nx = sc.map.shape
    return ny * nx * (sc.map.depth.layers if sc.map.depth is not None else 1)


def cost_errors(sc: Scenario, limits: WorldLimits, grid: bool = True) -> list[str]:
    """Reasons a world is too costly for a live session (empty when it is fine), each
    naming the server setting that bounds it; `grid=False` leaves the grid's size alone."""
    ny, nx = sc.map.shape
    nodes = grid_nodes(sc)
    size = f"{nx} x {ny}" + (f" x {sc.map.depth.layers}" if sc.is_3d else "")
    errs = []
    if grid and nodes > limits.max_grid_nodes:
        errs.append(
            f"map: a {size} grid has {nodes} nodes, more than the server's limit of "
            f"{limits.max_grid_nodes} (AUV_MAX_GRID_CELLS); use a coarser map.resolution "
            "or start the server with a larger AUV_MAX_GRID_CELLS")
    if len(sc.obstacles) > limits.max_obstacles:
        errs.append(f"obstacles: {len(sc.obstacles)} obstacles, more than the server's "
                    f"limit of {limits.max_obstacles} (AUV_MAX_OBSTACLES)")
    return errs


def blank(width: float = 100.0, height: float = 100.0, resolution: float = 0.5) -> Scenario:
    """An empty world: start near the lower-left corner, goal near the upper-right."""
    return parse_scenario({
        "format": 1, "name": "new-world", "description": "",
        "map": {"width": width, "height": height, "resolution": resolution},
        "start": {"x": 0.05 * width, "y": 0.05 * height, "heading": math.atan2(height, width)},
        "goal": {"x": 0.9 * width, "y": 0.9 * height, "tolerance": 1.0},
        "obstacles": [],
    })


def obstacles(sc: Scenario) -> list[dict[str, Any]]:
    """The world's obstacles in the file contract's form (fresh dicts)."""
    return [o.model_dump(mode="json", exclude_none=True) for o in sc.obstacles]


def describe(sc: Scenario, index: int) -> str:
    """`obstacles[i]` named by kind and position, e.g. "circle at (25.0, 35.0)"."""
    if not 0 <= index < len(sc.obstacles):
        return f"obstacles[{index}]"
    o = sc.obstacles[index]
    c = obstacle_geometry(o).centroid
    return f"{o.kind} at ({c.x:.1f}, {c.y:.1f})"


def _edited(sc: Scenario, changes: dict[str, Any], source: Scenario) -> Scenario:
    """`sc` with `changes`, renamed "<name>-edited" on its first edit (a saved file does not
    pass for the bundled one) with the description saying where it came from."""
    if not source.name.endswith("-edited") and "name" not in changes:
        changes["name"] = f"{source.name}-edited"[:120]
        note = f"Edited in the live sandbox from '{source.name}'."
        changes["description"] = f"{source.description} {note}".strip()
    return sc.with_changes(**changes)


def edit(sc: Scenario, **changes: Any) -> Scenario:
    """A validated copy with top-level fields replaced; ScenarioError names the field."""
    return _edited(sc, dict(changes), sc)


def add_obstacle(sc: Scenario, obstacle: dict[str, Any]) -> Scenario:
    return edit(sc, obstacles=obstacles(sc) + [obstacle])


def _check_index(sc: Scenario, index: int) -> None:
    if not 0 <= index < len(sc.obstacles):
        raise ScenarioError([f"obstacles[{index}]: no such obstacle"])


def remove_obstacle(sc: Scenario, index: int) -> Scenario:
    _check_index(sc, index)
    obs = obstacles(sc)
    del obs[index]
    return edit(sc, obstacles=obs)


def move_obstacle(sc: Scenario, index: int, dx: float, dy: float) -> Scenario:
    """Obstacle `index` translated by (dx, dy) metres."""
    _check_index(sc, index)
    obs = obstacles(sc)
    o = obs[index]
    if o["kind"] == "polygon":
        o["points"] = [[p[0] + dx, p[1] + dy] for p in o["points"]]
    elif o["kind"] == "circle":
        o["center"] = [o["center"][0] + dx, o["center"][1] + dy]
    else:
        o["origin"] = [o["origin"][0] + dx, o["origin"][1] + dy]
    return edit(sc, obstacles=obs)


def set_velocity(sc: Scenario, index: int, vx: float, vy: float) -> Scenario:
    """Constant velocity (m/s) of a polygon or circle; (0, 0) makes it static."""
    _check_index(sc, index)
    obs = obstacles(sc)
    o = obs[index]
    if o["kind"] == "raster":
        raise ScenarioError([f"obstacles[{index}].velocity: a raster cannot move"])
    if vx == 0 and vy == 0:
        o.pop("velocity", None)
    else:
        o["velocity"] = [float(vx), float(vy)]
    return edit(sc, obstacles=obs)


def set_start(sc: Scenario, x: float, y: float, heading: float | None = None) -> Scenario:
    h = sc.start.heading if heading is None else float(heading)
    return edit(sc, start={"x": float(x), "y": float(y), "heading": h, **_height(sc.start)})


def set_goal(sc: Scenario, x: float, y: float, tolerance: float | None = None) -> Scenario:
    tol = sc.goal.tolerance if tolerance is None else float(tolerance)
    return edit(sc, goal={"x": float(x), "y": float(y), "tolerance": tol, **_height(sc.goal)})


def _height(point) -> dict[str, float]:
    """A 3D world's start or goal keeps its height when moved in the plane."""
    return {} if point.z is None else {"z": float(point.z)}


def set_sensing(sc: Scenario, mode: str | None = None,
                sonar_range: float | None = None) -> Scenario:
    s = sc.sensing.model_dump(mode="json")
    if mode is not None:
        s["mode"] = mode
    if sonar_range is not None:
        s["sonar_range"] = float(sonar_range)
    return edit(sc, sensing=s)


# The current's direction offered in the World tab, relative to the start -> goal line.
CURRENT_DIRECTIONS = {"across the route, to the right": -math.pi / 2,
                      "across the route, to the left": math.pi / 2,
                      "with the route": 0.0, "against the route": math.pi}


def noise_presets() -> dict[str, dict[str, float] | None]:
    """Sonar noise levels of the World tab: the sonar's named levels (one place, the
    robustness study's too)."""
    from planner.sensing.sonar import NOISE_HIGH, NOISE_MODERATE

    return {"off": None, "moderate": dict(NOISE_MODERATE), "high": dict(NOISE_HIGH)}


def current_speed(sc: Scenario) -> float:
    """The current's largest speed, m/s: uniform |v|, a vortex's peak (at its core's
    edge), a grid's fastest sample; 0 in still water."""
    c = sc.environment.current
    if c is None:
        return 0.0
    if c.kind == "uniform":
        return math.hypot(*c.velocity)
    if c.kind == "vortex":
        return abs(c.circulation) / (2 * math.pi * c.core_radius)
    return float(np.hypot(np.asarray(c.u, float), np.asarray(c.v, float)).max())


def set_current(sc: Scenario, speed: float, direction: str | None = None) -> Scenario:
    """The current at `speed` m/s (0: still water). Still water or a uniform current
    becomes uniform along `direction` (a CURRENT_DIRECTIONS key, relative to the
    start -> goal line; default across the route, to the right); a vortex or a grid keeps
    its shape, scaled so its largest speed is `speed`."""
    if speed < 0:
        raise ScenarioError([f"environment.current: speed {speed} m/s is negative"])
    c = sc.environment.current
    if speed == 0:
        return edit(sc, environment={"current": None})
    if c is not None and c.kind != "uniform":
        f = speed / max(current_speed(sc), 1e-12)
        d = c.model_dump(mode="json")
        if c.kind == "vortex":
            d["circulation"] = c.circulation * f
        else:
            d["u"] = [[round(x * f, 9) for x in row] for row in c.u]
            d["v"] = [[round(x * f, 9) for x in row] for row in c.v]
        return edit(sc, environment={"current": d})
    turn = CURRENT_DIRECTIONS.get(direction or "across the route, to the right")
    if turn is None:
        raise ScenarioError([f"environment.current: unknown direction '{direction}'"])
    a = math.atan2(sc.goal.y - sc.start.y, sc.goal.x - sc.start.x) + turn
    v = [round(speed * math.cos(a), 9), round(speed * math.sin(a), 9)]
    return edit(sc, environment={"current": {"kind": "uniform", "velocity": v}})


def set_noise(sc: Scenario, noise: dict[str, float] | None) -> Scenario:
    """`sensing.noise` (None: a perfect sonar); out-of-range values name the field."""
    s = sc.sensing.model_dump(mode="json")
    s["noise"] = None if noise is None else dict(noise)
    return edit(sc, sensing=s)


def set_track_movers(sc: Scenario, on: bool) -> Scenario:
    s = sc.sensing.model_dump(mode="json")
    s["track_movers"] = bool(on)
    return edit(sc, sensing=s)


def set_hull(sc: Scenario, radius: float) -> Scenario:
    """`vehicle.radius` in m (0: the paper's point vehicle); a hull that would overlap an
    obstacle at the start is refused, naming it."""
    return edit(sc, vehicle={"radius": float(radius)})


def set_planner(sc: Scenario, name: str, params: dict[str, Any]) -> Scenario:
    """The file's planner section; a planner outside the file contract's list keeps the
    file as it was (the live run still uses it)."""
    try:
        return sc.with_changes(planner={"name": name, "params": dict(params)})
    except ScenarioError:
        return sc


def brush_cell(sc: Scenario) -> float:
    m = sc.map
    return max(m.resolution, min(m.width, m.height) / 100.0)


def paint(sc: Scenario, points: list[tuple[float, float]], radius: float,
          erase: bool = False) -> Scenario | None:
    """Brush (or erase) raster cells within `radius` m of a stroke's points.

    Painting goes into one raster obstacle covering the map (created on first use);
    erasing clears cells of every raster obstacle. None when nothing changed."""
    if not points:
        return None
    obs = obstacles(sc)
    pts = np.asarray(points, float).reshape(-1, 2)
    m = sc.map
    if not erase:
        layer = next((i for i, o in enumerate(obs) if o["kind"] == "raster"
                      and tuple(o["origin"]) == (0.0, 0.0)
                      and len(o["rows"][0]) * o["cell"] >= m.width - 1e-9
                      and len(o["rows"]) * o["cell"] >= m.height - 1e-9), None)
        if layer is None:
            cell = brush_cell(sc)
            nx, ny = math.ceil(m.width / cell), math.ceil(m.height / cell)
            obs.append({"kind": "raster", "origin": [0.0, 0.0], "cell": cell,
                        "rows": ["." * nx] * ny})
            layer = len(obs) - 1
        targets = [layer]
    else:
        targets = [i for i, o in enumerate(obs) if o["kind"] == "raster"]
    changed = False
    for i in targets:
        o = obs[i]
        grid = np.array([list(r) for r in o["rows"]])
        ny, nx = grid.shape
        cell, (ox, oy) = o["cell"], o["origin"]
        cx = ox + (np.arange(nx) + 0.5) * cell
        cy = oy + (ny - 1 - np.arange(ny) + 0.5) * cell  # row 0 is the top
        X, Y = np.meshgrid(cx, cy)
        hit = np.zeros(grid.shape, bool)
        for px, py in pts:
            hit |= (X - px) ** 2 + (Y - py) ** 2 <= radius**2
        hit &= (grid != ".") if erase else (grid == ".")
        if hit.any():
            grid[hit] = "." if erase else "#"
            changed = True
            o["rows"] = ["".join(r) for r in grid]
    return edit(sc, obstacles=obs) if changed else None


def coast(bbox: str, size: float, progress=None) -> Scenario:
    """The real coast in `bbox` ("lon_min,lat_min,lon_max,lat_max") as a `size` x `size` m
    world, by planner.worlds.coast.import_coast; ScenarioError naming the input at fault
    (or the missing importer)."""
    try:
        from planner.worlds.coast import import_coast
    except ImportError:
        raise ScenarioError(["coast: the coast importer is not installed in this build "
                             "(planner.worlds.coast)"]) from None
    try:
        return import_coast(bbox, size=size, progress=progress)
    except ValueError as exc:  # CoastError names the input at fault
        raise ScenarioError([f"coast: {exc}"]) from None


class History:
    """The undo stack: earlier worlds, newest last, at most `MAX_UNDO`."""

    def __init__(self) -> None:
        self._stack: list[Scenario] = []

    def push(self, sc: Scenario) -> None:
        self._stack.append(sc)
        del self._stack[:-MAX_UNDO]

    def pop(self) -> Scenario | None:
        return self._stack.pop() if self._stack else None

    def __bool__(self) -> bool:
        return bool(self._stack)
