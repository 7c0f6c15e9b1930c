"""Generate the bundled "coastal" scenario (``scenarios/coastal.json``).

The map is real coastline data: the 1 km GLOBE land mask shipped with the
``global-land-mask`` package (``globe.is_land``), sampled on a 100 x 100 grid over the
Zhoushan archipelago off Zhejiang, China -- latitude 30.4 N (top row) down to 29.5 N
(bottom row), longitude 121.6 E (left) to 122.6 E (right), both ranges inclusive
(``np.linspace``).  The grid is scaled to a 100 m x 100 m map, so one raster cell is
1 m x 1 m; x grows eastwards (longitude) and y northwards (latitude).

Start and goal are hard-coded (chosen by exploration) in open water on opposite sides
of the islands: the vehicle starts in the strait between the Ningbo mainland and the
southern islands (south-west) and must reach the channel between Zhoushan Island and the
islands to its north (north-east).  At 1 km data resolution the channels through the
middle of the archipelago are only 1-3 cells wide, so with the required 1.5 m clearance
they are closed; the shortest safe route therefore leaves the strait to the south-east
through a ~4 m gap between an islet and the southern islands, rounds the eastern islands
through a ~5.7 m gap and enters the northern channel from the east -- about 1.8 times
the straight-line distance.  The script checks,
and asserts, that

* start and goal lie at least 4 m from any land cell and 3 m from the map border;
* the straight segment from start to goal crosses land;
* the goal is reachable from the start with at least 1.5 m clearance from land
  (land rasterised at 0.5 m, water eroded by 1.5 m with ``skfmm.distance``, reachability
  by ``skfmm.travel_time`` from the goal);

and prints the fast-marching shortest-route lengths (speed 1, 0.5 m grid) with and
without the clearance requirement, the straight-line distance and the narrowest
channel the clearance route goes through.  The start heading is the direction of
steepest descent of the clearance travel-time field at the start.

Run from anywhere (needs ``global-land-mask``, a dev dependency)::

    python scenarios/generators/coastal.py [--out PATH] [--plot PNG]

The output is deterministic: re-running regenerates exactly the same file.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import skfmm
from global_land_mask import globe

# --- data window ------------------------------------------------------------------------
LAT_TOP, LAT_BOTTOM = 30.4, 29.5
LON_LEFT, LON_RIGHT = 121.6, 122.6
N_CELLS = 100  # raster is N_CELLS x N_CELLS
MAP_SIZE = 100.0  # metres, square map
CELL = MAP_SIZE / N_CELLS  # 1.0 m per raster cell

# --- scenario -----------------------------------------------------------------------------
START = (32.0, 22.0)  # strait between the mainland and the southern islands
GOAL = (66.0, 74.0)  # channel between Zhoushan Island and the islands to its north
GOAL_TOLERANCE = 1.0
MAP_RESOLUTION = 0.5

# --- checks -------------------------------------------------------------------------------
FMM_RES = 0.5  # metres per fast-marching grid node
CLEARANCE = 1.5  # required route clearance from land, metres
MIN_LAND_DIST = 4.0  # start/goal distance from any land cell, metres
MIN_BORDER_DIST = 3.0  # start/goal distance from the map border, metres
MIN_DETOUR = 1.5  # clearance route must be at least this many times the straight line

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "coastal.json"

Point = tuple[float, float]


def land_mask() -> np.ndarray:
    """Boolean land mask, shape (N_CELLS, N_CELLS); row 0 is the top (northern) row."""
    lat = np.linspace(LAT_TOP, LAT_BOTTOM, N_CELLS)
    lon = np.linspace(LON_LEFT, LON_RIGHT, N_CELLS)
    lon_grid, lat_grid = np.meshgrid(lon, lat)
    return np.asarray(globe.is_land(lat_grid, lon_grid), dtype=bool)


def raster_rows(mask: np.ndarray) -> list[str]:
    """Encode the mask as raster strings, first string = top row, '#' land, '.' water."""
    return ["".join("#" if v else "." for v in row) for row in mask]


def is_land_at(mask: np.ndarray, x: float, y: float) -> bool:
    """Whether the point (x, y) in metres lies in a land cell (outside the map: False)."""
    c = math.floor(x / CELL)
    r = math.floor(y / CELL)
    if not (0 <= c < N_CELLS and 0 <= r < N_CELLS):
        return False
    return bool(mask[N_CELLS - 1 - r, c])


def land_distance(mask: np.ndarray, p: Point) -> float:
    """Exact Euclidean distance from p to the nearest land cell (a closed square)."""
    rows, cols = np.nonzero(mask)
    x0 = cols * CELL
    y0 = (N_CELLS - 1 - rows) * CELL
    dx = np.maximum(np.maximum(x0 - p[0], p[0] - (x0 + CELL)), 0.0)
    dy = np.maximum(np.maximum(y0 - p[1], p[1] - (y0 + CELL)), 0.0)
    return float(np.min(np.hypot(dx, dy)))


def segment_crosses_land(mask: np.ndarray, a: Point, b: Point, step: float = 0.01) -> bool:
    """Whether the straight segment a-b passes through a land cell (dense sampling)."""
    n = max(2, math.ceil(math.dist(a, b) / step) + 1)
    return any(
        is_land_at(mask, a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        for t in np.linspace(0.0, 1.0, n)
    )


def fine_grid(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Land rasterised at FMM_RES: (land[iy, ix], X, Y) with nodes at sub-cell centres.

    Index iy counts from the bottom (y = 0) upwards.
    """
    k = round(CELL / FMM_RES)
    land = np.kron(mask[::-1], np.ones((k, k), dtype=bool))
    xs = (np.arange(land.shape[1]) + 0.5) * FMM_RES
    ys = (np.arange(land.shape[0]) + 0.5) * FMM_RES
    x_grid, y_grid = np.meshgrid(xs, ys)
    return land, x_grid, y_grid


def clearance_field(land: np.ndarray) -> np.ndarray:
    """Signed distance (m) of every node to the coastline: > 0 in water, < 0 on land."""
    phi = np.where(land, -1.0, 1.0)
    # The zero level set lies midway between land and water nodes: the cell edges.
    return np.asarray(skfmm.distance(phi, dx=FMM_RES))


def travel_time(
    blocked: np.ndarray, x_grid: np.ndarray, y_grid: np.ndarray, goal: Point
) -> np.ndarray:
    """Fast-marching distance to the goal (speed 1) avoiding blocked nodes; inf if unreachable."""
    radius = FMM_RES  # seed disc around the goal; always contains at least one node
    phi = np.hypot(x_grid - goal[0], y_grid - goal[1]) - radius
    phi = np.ma.MaskedArray(phi, blocked)
    t = skfmm.travel_time(phi, np.ones_like(x_grid), dx=FMM_RES, order=2)
    t = np.ma.filled(np.ma.MaskedArray(t), np.inf)
    return np.where(phi.data < 0, 0.0, t) + radius


def sample(field: np.ndarray, x: float, y: float) -> float:
    """Bilinear interpolation of a node field at (x, y); inf if any corner is inf/outside."""
    u = x / FMM_RES - 0.5
    v = y / FMM_RES - 0.5
    i, j = math.floor(v), math.floor(u)
    if not (0 <= i < field.shape[0] - 1 and 0 <= j < field.shape[1] - 1):
        return math.inf
    fu, fv = u - j, v - i
    corners = field[i : i + 2, j : j + 2]
    if not np.all(np.isfinite(corners)):
        return math.inf
    w = np.array([[(1 - fv) * (1 - fu), (1 - fv) * fu], [fv * (1 - fu), fv * fu]])
    return float(np.sum(w * corners))


def descent_heading(field: np.ndarray, p: Point, h: float = FMM_RES) -> float:
    """Heading (rad, from +x counter-clockwise) of steepest descent of field at p."""
    gx = (sample(field, p[0] + h, p[1]) - sample(field, p[0] - h, p[1])) / (2 * h)
    gy = (sample(field, p[0], p[1] + h) - sample(field, p[0], p[1] - h)) / (2 * h)
    assert math.isfinite(gx) and math.isfinite(gy), "travel-time field undefined at start"
    return math.atan2(-gy, -gx)


def trace_route(field: np.ndarray, start: Point, goal: Point, step: float = 0.1) -> np.ndarray:
    """Follow the travel-time field downhill from start to goal; returns (n, 2) points."""
    angles = np.linspace(0.0, 2 * math.pi, 360, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) * step
    p = np.array(start, dtype=float)
    t = sample(field, *p)
    route = [p.copy()]
    for _ in range(100_000):
        if math.dist(p, goal) <= FMM_RES + step:  # inside the seed disc
            break
        values = [sample(field, p[0] + d[0], p[1] + d[1]) for d in ring]
        best = int(np.argmin(values))
        assert values[best] < t, f"route tracing stalled at {tuple(p)}"
        p = p + ring[best]
        t = values[best]
        route.append(p.copy())
    else:
        raise AssertionError("route tracing did not reach the goal")
    route.append(np.array(goal, dtype=float))
    return np.array(route)


def ray_to_land(mask: np.ndarray, p: np.ndarray, d: np.ndarray, max_len: float) -> float:
    """Distance along the unit direction d from p to the first land cell (inf: none / border)."""
    for s in np.arange(0.0, max_len, 0.02):
        x, y = p + s * d
        if not (0.0 <= x < MAP_SIZE and 0.0 <= y < MAP_SIZE):
            return math.inf
        if is_land_at(mask, x, y):
            return float(s)
    return math.inf


def narrowest_channel(
    mask: np.ndarray, route: np.ndarray, max_len: float = 30.0
) -> tuple[float, np.ndarray]:
    """Smallest land-to-land width measured perpendicular to the route, and where."""
    best, where = math.inf, route[0]
    for k in range(1, len(route) - 1):
        tangent = route[k + 1] - route[k - 1]
        norm = np.hypot(*tangent)
        if norm == 0:
            continue
        normal = np.array([-tangent[1], tangent[0]]) / norm
        width = ray_to_land(mask, route[k], normal, max_len) + ray_to_land(
            mask, route[k], -normal, max_len
        )
        if width < best:
            best, where = width, route[k]
    return best, where


def polyline_length(route: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(route, axis=0).T)))


def build(plot: Path | None = None) -> dict:
    """Build the scenario dict, running (and asserting) all checks; prints the figures."""
    mask = land_mask()
    assert mask.shape == (N_CELLS, N_CELLS)

    for name, p in (("start", START), ("goal", GOAL)):
        border = min(p[0], p[1], MAP_SIZE - p[0], MAP_SIZE - p[1])
        assert border >= MIN_BORDER_DIST, f"{name} {p} only {border:.2f} m from the border"
        dist = land_distance(mask, p)
        assert dist >= MIN_LAND_DIST, f"{name} {p} only {dist:.2f} m from land"
        print(f"{name}: {p}  land distance {dist:.2f} m, border distance {border:.2f} m")

    straight = math.dist(START, GOAL)
    assert segment_crosses_land(mask, START, GOAL), "straight start-goal segment misses land"

    land, x_grid, y_grid = fine_grid(mask)
    clearance = clearance_field(land)
    t_free = travel_time(land, x_grid, y_grid, GOAL)
    t_safe = travel_time(clearance < CLEARANCE, x_grid, y_grid, GOAL)
    length_free = sample(t_free, *START)
    length_safe = sample(t_safe, *START)
    assert math.isfinite(length_free), "goal unreachable from start"
    assert math.isfinite(length_safe), f"no route with {CLEARANCE} m clearance from land"
    assert length_safe >= MIN_DETOUR * straight, "route is not clearly longer than straight"

    heading = round(descent_heading(t_safe, START), 3)
    route = trace_route(t_safe, START, GOAL)
    width, where = narrowest_channel(mask, route)

    print(f"straight-line distance:           {straight:7.2f} m (crosses land)")
    print(f"shortest water route (no margin): {length_free:7.2f} m")
    print(f"shortest route, {CLEARANCE} m clearance: {length_safe:7.2f} m")
    print(f"traced clearance route polyline:  {polyline_length(route):7.2f} m")
    print(f"narrowest channel on that route:  {width:7.2f} m near ({where[0]:.1f}, {where[1]:.1f})")
    print(f"start heading: {heading} rad ({math.degrees(heading):.1f} deg)")

    if plot is not None:
        render(mask, route, heading, plot)

    return {
        "format": 1,
        "name": "coastal",
        "description": (
            "Zhoushan archipelago (Zhejiang, China), 29.5-30.4 N x 121.6-122.6 E, from the "
            "global-land-mask 1 km GLOBE land mask scaled to 100 m x 100 m; the vehicle must "
            "wind between the islands from the mainland strait in the south-west to the "
            "channel north of Zhoushan Island in the north-east. "
            "The whole map is known in advance (global sensing)."
        ),
        "map": {"width": MAP_SIZE, "height": MAP_SIZE, "resolution": MAP_RESOLUTION},
        "start": {"x": START[0], "y": START[1], "heading": heading},
        "goal": {"x": GOAL[0], "y": GOAL[1], "tolerance": GOAL_TOLERANCE},
        "obstacles": [
            {"kind": "raster", "origin": [0, 0], "cell": CELL, "rows": raster_rows(mask)}
        ],
        "sensing": {"mode": "global", "sonar_range": 30.0},
        "planner": {"name": "mpc-fmcbf", "params": {}},
        "simulation": {"dt": 0.01, "max_time": 400.0, "seed": 0},
        "metadata": {
            "source": "global-land-mask 1.0.0 (GLOBE 1 km)",
            "lat": [LAT_TOP, LAT_BOTTOM],
            "lon": [LON_LEFT, LON_RIGHT],
            "generator": "scenarios/generators/coastal.py",
        },
    }


def render(mask: np.ndarray, route: np.ndarray, heading: float, path: Path) -> None:
    """Save a quick check plot of the map, start, goal and clearance route."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8))
    ax.imshow(mask, cmap="Greys", vmin=0, vmax=1.6, extent=(0, MAP_SIZE, 0, MAP_SIZE))
    ax.plot(route[:, 0], route[:, 1], "b-", lw=1.5, label="shortest route (1.5 m clearance)")
    ax.plot(*START, "go", ms=8, label="start")
    ax.arrow(*START, 5 * math.cos(heading), 5 * math.sin(heading), color="g", width=0.4)
    ax.plot(*GOAL, "r*", ms=12, label="goal")
    ax.plot([START[0], GOAL[0]], [START[1], GOAL[1]], "k:", lw=1, label="straight line")
    ax.set_xlim(0, MAP_SIZE)
    ax.set_ylim(0, MAP_SIZE)
    ax.set_aspect("equal")
    ax.legend(loc="upper left")
    ax.set_title("coastal: Zhoushan archipelago")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output JSON path")
    parser.add_argument("--plot", type=Path, default=None, help="also save a check PNG here")
    args = parser.parse_args()
    scenario = build(args.plot)
    args.out.write_text(json.dumps(scenario, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
