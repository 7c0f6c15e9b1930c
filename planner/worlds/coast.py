"""Real coastlines as scenarios: the GSHHG shorelines at full resolution, offline.

A box of longitude and latitude (degrees; west < east, south < north) is sampled onto
a square map of side `size` metres: x grows east with longitude and y north with
latitude, both linear in degrees, so the box is stretched to the square (the two
scales, metres of map per kilometre of Earth, are in the scenario's `metadata`). The
land is one `raster` obstacle of `cell`-metre cells, by default twice the field
resolution so that grid nodes sit at cell centres and a one-cell channel stays open
(as `import-map` does). A cell is land when at least half of its 3 x 3 sample points
lie on land in GSHHG (Wessel & Smith 1996) level 1, the ocean shoreline; lakes count as
land.

The land/water answers come from the optional `roaring-landmask` package (a 100 MB
wheel that takes about 10 s to load, once per process): `pip install
'auv-sandbox[coast]'`. Nothing else here needs it, and the scenarios made with it are
ordinary files.

Start and goal, unless given, are two points of open water far apart: both at least
`clearance` metres (default 2) from land and from the map's edge, joined through water
that keeps that clearance, by a route at most 3 % (+1 cell) longer than the shortest
route through any water, so that the shortest route needs no narrower passage. Of such
pairs the one with (approximately: farthest-point sweeps of a fast-marching distance)
the longest route is taken. A given point must lie in water; the missing one is then
the farthest open-water point reachable from it.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import skfmm
from scipy import ndimage

from planner.contract.scenario import MAX_GRID_CELLS, Scenario, ScenarioError, parse_scenario

INSTALL_HINT = "pip install 'auv-sandbox[coast]'  (or: pip install 'roaring-landmask>=0.11')"
SUPERSAMPLE = 3  # sample points per cell side
MAX_SPAN_DEG = 20.0  # widest box side, degrees
MAX_RASTER_SIDE = 4000  # the scenario contract's raster limit
KM_PER_DEG_LAT = 111.32
SHORTCUT = 0.03  # a picked pair's clear route is at most this much longer than any route

Progress = Callable[[str], None]
XY = tuple[float, float]


class CoastError(ValueError):
    """Bad input or a box that gives no usable world; `field` names the input at fault
    ('bbox', 'size', 'resolution', 'cell', 'start', 'goal', 'sensing' or 'extra')."""

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class CoastExtraMissing(CoastError):
    """The optional `roaring-landmask` package is not installed."""

    def __init__(self) -> None:
        super().__init__("extra", "real coastlines need the optional package "
                         f"roaring-landmask, which is not installed; install it with: "
                         f"{INSTALL_HINT}")


@dataclass(frozen=True)
class BBox:
    """A longitude/latitude box in degrees."""

    west: float
    south: float
    east: float
    north: float

    @classmethod
    def parse(cls, spec: str | Sequence[float]) -> BBox:
        """From 'WEST,SOUTH,EAST,NORTH' or a sequence of four numbers; raises CoastError."""
        if isinstance(spec, str):
            parts = [p.strip() for p in spec.split(",")]
            try:
                values = [float(p) for p in parts]
            except ValueError:
                raise CoastError("bbox", f"{spec!r}: expected WEST,SOUTH,EAST,NORTH in "
                                 "degrees, e.g. 15.0,43.5,15.7,44.1") from None
        else:
            try:
                values = [float(v) for v in spec]
            except (TypeError, ValueError):
                raise CoastError("bbox", "expected four numbers [west, south, east, north]") \
                    from None
        if len(values) != 4:
            raise CoastError("bbox", f"expected four numbers WEST,SOUTH,EAST,NORTH, got "
                             f"{len(values)}")
        box = cls(*values)
        box.check()
        return box

    def check(self) -> None:
        w, s, e, n = self.west, self.south, self.east, self.north
        if not all(math.isfinite(v) for v in (w, s, e, n)):
            raise CoastError("bbox", "every value must be a finite number of degrees")
        if not (-180 <= w <= 180 and -180 <= e <= 180):
            raise CoastError("bbox", f"longitudes must lie in [-180, 180], got {w:g} and {e:g}")
        if not (-90 <= s <= 90 and -90 <= n <= 90):
            raise CoastError("bbox", f"latitudes must lie in [-90, 90], got {s:g} and {n:g}")
        if not w < e:
            raise CoastError("bbox", f"west ({w:g}) must be less than east ({e:g}); a box "
                             "across the antimeridian is not supported")
        if not s < n:
            raise CoastError("bbox", f"south ({s:g}) must be less than north ({n:g})")
        if max(e - w, n - s) > MAX_SPAN_DEG:
            raise CoastError("bbox", f"sides of at most {MAX_SPAN_DEG:g} degrees, got "
                             f"{e - w:g} x {n - s:g}")

    def extent_km(self) -> XY:
        """(east-west, north-south) extent in kilometres at the box's middle latitude."""
        mid = math.radians((self.south + self.north) / 2)
        return ((self.east - self.west) * KM_PER_DEG_LAT * math.cos(mid),
                (self.north - self.south) * KM_PER_DEG_LAT)

    def label(self) -> str:
        def lon(v: float) -> str:
            return f"{abs(v):g} {'E' if v >= 0 else 'W'}"

        def lat(v: float) -> str:
            return f"{abs(v):g} {'N' if v >= 0 else 'S'}"

        return f"{lon(self.west)} - {lon(self.east)}, {lat(self.south)} - {lat(self.north)}"


# -- the land mask ----------------------------------------------------------------------
_LOAD_LOCK = threading.Lock()


@lru_cache(maxsize=1)
def _load() -> Any:
    from roaring_landmask import RoaringLandmask

    return RoaringLandmask.new()


def landmask(progress: Progress | None = None) -> Any:
    """The GSHHG land mask (a `roaring_landmask.RoaringLandmask`), loaded once per
    process. Raises CoastExtraMissing when the package is not installed."""
    try:
        import roaring_landmask  # noqa: F401
    except ImportError:
        raise CoastExtraMissing() from None
    with _LOAD_LOCK:  # concurrent callers (REST threads) wait for one load
        if _load.cache_info().currsize:
            return _load()
        if progress:
            progress("loading the GSHHG land mask (about 10 s, once per process)")
        t0 = time.monotonic()
        mask = _load()
    if progress:
        progress(f"land mask loaded in {time.monotonic() - t0:.1f} s")
    return mask


def landmask_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("roaring-landmask")
    except PackageNotFoundError:
        return "unknown"


def land_cells(mask: Any, box: BBox, n: int, supersample: int = SUPERSAMPLE) -> np.ndarray:
    """Land cells (n, n), row 0 the northern row: a cell is land when at least half of its
    supersample x supersample points are."""
    k = supersample
    f = (np.arange(n * k) + 0.5) / (n * k)  # sample positions, fractions of the side
    lon = box.west + f * (box.east - box.west)
    lat = box.north - f * (box.north - box.south)
    lon_g, lat_g = np.meshgrid(lon, lat)
    hits = np.asarray(mask.contains_many(lon_g.ravel(), lat_g.ravel()), bool)
    votes = hits.reshape(n, k, n, k).sum(axis=(1, 3))
    return votes * 2 >= k * k


# -- start and goal ---------------------------------------------------------------------
def clearance_cells(land: np.ndarray, cell: float) -> np.ndarray:
    """A lower bound on each cell centre's distance to land and to the map's edge, m."""
    if land.any():
        d = (ndimage.distance_transform_edt(~land) - math.sqrt(0.5)) * cell
    else:
        d = np.full(land.shape, np.inf)
    n_rows, n_cols = land.shape
    i, j = np.indices(land.shape)
    edge = (np.minimum.reduce([i, j, n_rows - 1 - i, n_cols - 1 - j]) + 0.5) * cell
    return np.where(land, 0.0, np.minimum(d, edge))


def route_distance(region: np.ndarray, seed: tuple[int, int], cell: float) -> np.ndarray:
    """Fast-marching distance (m) from the centre of cell `seed` through `region`; inf
    outside it and where it cannot reach."""
    phi = np.ones(region.shape)
    phi[seed] = -1.0
    d = skfmm.distance(np.ma.MaskedArray(phi, ~region), dx=cell)
    out = np.ma.filled(np.ma.MaskedArray(d), np.inf).astype(float)
    out[seed] = 0.0
    return np.where(region, out + 0.5 * cell * (out > 0), np.inf)


def _farthest(dist: np.ndarray, candidates: np.ndarray) -> tuple[int, int] | None:
    d = np.where(candidates & np.isfinite(dist), dist, -1.0)
    k = int(np.argmax(d))
    return None if d.flat[k] < 0 else (k // d.shape[1], k % d.shape[1])


def _cell_of(p: XY, n: int, cell: float) -> tuple[int, int]:
    j = min(n - 1, max(0, int(p[0] // cell)))
    i = min(n - 1, max(0, n - 1 - int(p[1] // cell)))
    return i, j


def _centre(ij: tuple[int, int], n: int, cell: float) -> XY:
    i, j = ij
    return (round((j + 0.5) * cell, 3), round((n - i - 0.5) * cell, 3))


def _descent_heading(dist: np.ndarray, ij: tuple[int, int]) -> float:
    """Heading (rad) towards the lowest finite route distance on a ring of 2 cells."""
    best, heading = math.inf, 0.0
    for a in np.linspace(0.0, 2 * math.pi, 48, endpoint=False):
        i = ij[0] - round(2 * math.sin(a))  # rows count southwards
        j = ij[1] + round(2 * math.cos(a))
        if 0 <= i < dist.shape[0] and 0 <= j < dist.shape[1] and dist[i, j] < best:
            best, heading = float(dist[i, j]), float(a)
    return heading


@dataclass(frozen=True)
class Endpoints:
    start: XY
    goal: XY
    heading: float
    route: float
    """Length of the shortest route between them through water keeping the clearance
    (or through any water, when a given point lies closer to land), m."""


def pick_endpoints(land: np.ndarray, cell: float, start: XY | None, goal: XY | None,
                   clearance: float) -> Endpoints:
    """Start and goal as described in the module docstring; raises CoastError."""
    n = land.shape[0]
    water = ~land
    if not water.any():
        raise CoastError("bbox", "the box has no water (every cell is land in GSHHG; "
                         "lakes count as land)")
    for name, p in (("start", start), ("goal", goal)):
        if p is not None:
            side = n * cell
            if not (0 <= p[0] <= side and 0 <= p[1] <= side):
                raise CoastError(name, f"({p[0]:g}, {p[1]:g}) lies outside the "
                                 f"{side:g} x {side:g} m map")
            if land[_cell_of(p, n, cell)]:
                raise CoastError(name, f"({p[0]:g}, {p[1]:g}) is on land")
    safe = clearance_cells(land, cell) >= clearance
    min_route = max(10.0, n * cell / 10)
    if start is not None and goal is not None:
        s, g = _cell_of(start, n, cell), _cell_of(goal, n, cell)
        lab, _ = ndimage.label(water)
        if lab[s] != lab[g]:
            raise CoastError("goal", "start and goal are not joined by water")
        d = route_distance(lab == lab[g], g, cell)
        return Endpoints(start, goal, _descent_heading(d, s), float(d[s]))
    if not safe.any():
        raise CoastError("bbox", f"no open water at least {clearance:g} m from land and from "
                         "the map's edge; widen the box, raise the size or give --start "
                         "and --goal")
    if start is None and goal is None:
        lab, count = ndimage.label(safe)
        sizes = np.bincount(lab.ravel())[1:]
        region = lab == int(np.argmax(sizes)) + 1
        seed = tuple(int(v) for v in np.argwhere(region)[0])
        a = _farthest(route_distance(region, seed, cell), region)
        wet = ndimage.label(water)[0]
        b = a
        for _ in range(2):  # two sweeps, each to the farthest point with no narrow shortcut
            a = b
            d_a = route_distance(region, a, cell)
            d_any = route_distance(wet == wet[a], a, cell)
            b = _farthest(d_a, region & (d_any * (1 + SHORTCUT) + cell >= d_a))
        route = float(d_a[b])
        if route < min_route:
            raise CoastError("bbox", f"no two points of open water (at least {clearance:g} m "
                             f"from land) joined by water and at least {min_route:g} m "
                             f"apart; the longest such route is {route:.1f} m")
        # the start is the southern or western one, so that a file reads the same each time
        s, g = sorted([a, b], key=lambda ij: (-ij[0], ij[1]))
        d_g = route_distance(region, g, cell)
        return Endpoints(_centre(s, n, cell), _centre(g, n, cell),
                         _descent_heading(d_g, s), float(d_g[s]))
    given, name = (start, "start") if start is not None else (goal, "goal")
    other = "goal" if name == "start" else "start"
    gi = _cell_of(given, n, cell)
    lab, _ = ndimage.label(water)
    d = route_distance(lab == lab[gi], gi, cell)
    far = _farthest(d, safe)
    if far is None or d[far] < min_route:
        raise CoastError(other, f"no open water at least {clearance:g} m from land joined "
                         f"by water to the {name} and at least {min_route:g} m from it; "
                         f"give --{other}")
    p = _centre(far, n, cell)
    if name == "start":
        d_g = route_distance(lab == lab[far], far, cell)
        return Endpoints(given, p, _descent_heading(d_g, gi), float(d_g[gi]))
    return Endpoints(p, given, _descent_heading(d, far), float(d[far]))


# -- the scenario -----------------------------------------------------------------------
def check_sizes(size: float, resolution: float, cell: float | None) -> tuple[int, float]:
    """(cells per side, cell size in m) for the inputs; raises CoastError naming one."""
    for name, v in (("size", size), ("resolution", resolution)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise CoastError(name, f"must be a number > 0, got {v!r}")
    if resolution > size / 4:
        raise CoastError("resolution", f"{resolution:g} m is too coarse for a {size:g} m map "
                         "(at most size / 4)")
    side_nodes = size / resolution + 1  # compared as a float: huge ratios must not overflow
    if side_nodes * side_nodes > MAX_GRID_CELLS:
        raise CoastError("resolution", f"a {size:g} m map at {resolution:g} m has "
                         f"{side_nodes * side_nodes:.3g} grid nodes, more than "
                         f"{MAX_GRID_CELLS}; use a coarser resolution")
    if cell is None:
        cell = 2 * resolution
    if not (isinstance(cell, int | float) and math.isfinite(cell) and 0 < cell <= size / 4):
        raise CoastError("cell", f"must be a number in (0, size / 4], got {cell!r}")
    if size / cell > MAX_RASTER_SIDE + 0.5:
        raise CoastError("cell", f"{size / cell:.3g} raster cells per side, more than "
                         f"{MAX_RASTER_SIDE}; use larger cells")
    n = max(1, round(size / cell))
    return n, size / n


def coast_scenario(land: np.ndarray, box: BBox, size: float, resolution: float,
                   ends: Endpoints, sensing: str = "local", name: str = "coast",
                   sonar_range: float = 30.0, depth: Any = None) -> Scenario:
    """The scenario of land cells `land` (row 0 north) over `box` on a size x size map;
    `depth` (planner.worlds.coast_depth.ShelfDepth): a 3D world on the shelf model."""
    n = land.shape[0]
    cell = size / n
    km_x, km_y = box.extent_km()
    rows = ["".join("#" if v else "." for v in row) for row in land]
    # about three times the time the route takes at 1 m/s, and never under two minutes
    max_time = float(min(36000.0, max(120.0, 10 * math.ceil((3 * ends.route + 60) / 10))))
    data = {
        "format": 1,
        "name": name,
        "description": (
            f"Real coastline: GSHHG full-resolution shorelines (roaring-landmask), box "
            f"{box.label()} ({km_x:.1f} x {km_y:.1f} km) scaled to a {size:g} x {size:g} m "
            f"map of {n} x {n} cells of {cell:g} m. {sensing.capitalize()} sensing."),
        "map": {"width": size, "height": size, "resolution": resolution},
        "start": {"x": ends.start[0], "y": ends.start[1], "heading": round(ends.heading, 3)},
        "goal": {"x": ends.goal[0], "y": ends.goal[1], "tolerance": 1.0},
        "obstacles": [{"kind": "raster", "origin": [0.0, 0.0], "cell": cell, "rows": rows}],
        "sensing": {"mode": sensing, "sonar_range": sonar_range},
        "simulation": {"dt": 0.01, "max_time": max_time, "seed": 0},
        "metadata": {
            "source": f"GSHHG full resolution via roaring-landmask {landmask_version()}",
            "bbox": [box.west, box.south, box.east, box.north],
            "extent_km": [round(km_x, 3), round(km_y, 3)],
            "metres_per_km": [round(size / km_x, 6), round(size / km_y, 6)],
            "supersample": SUPERSAMPLE,
            "route_estimate_m": round(ends.route, 1),
        },
    }
    if depth is not None:
        from planner.worlds.coast_depth import add_depth

        data = add_depth(data, land, cell, depth, resolution)
    try:
        return parse_scenario(data)
    except ScenarioError as exc:  # a point the land sampling missed, say
        field = "start" if exc.errors[0].startswith("start") else (
            "goal" if exc.errors[0].startswith("goal") else "bbox")
        raise CoastError(field, "; ".join(exc.errors)) from None


def import_coast(bbox: str | Sequence[float] | BBox, size: float = 100.0,
                 resolution: float = 0.5, start: XY | None = None, goal: XY | None = None,
                 sensing: str = "local", progress: Progress | None = None, *,
                 cell: float | None = None, name: str = "coast", clearance: float = 2.0,
                 sonar_range: float = 30.0, depth: Any = None) -> Scenario:
    """A scenario of the real coast in `bbox` (module docstring); raises CoastError (a
    ValueError) naming the input at fault, CoastExtraMissing without the extra.
    `progress(message)` hears about each stage, the mask's ~10 s load first. `depth`
    (planner.worlds.coast_depth.ShelfDepth): a 3D world, the seabed deepening offshore."""
    box = bbox if isinstance(bbox, BBox) else BBox.parse(bbox)
    box.check()
    if sensing not in ("local", "global"):
        raise CoastError("sensing", f"must be 'local' or 'global', got {sensing!r}")
    n, cell = check_sizes(size, resolution, cell)
    if not (math.isfinite(clearance) and 0 <= clearance <= size / 4):
        raise CoastError("clearance", f"must be in [0, size / 4], got {clearance!r}")
    bad = depth.check() if depth is not None else None
    if bad is not None:
        flag, _, message = bad.partition(": ")
        raise CoastError(flag, message)
    mask = landmask(progress)
    if progress:
        progress(f"sampling {n} x {n} cells of {cell:g} m ({SUPERSAMPLE} x {SUPERSAMPLE} "
                 "points each)")
    land = land_cells(mask, box, n)
    if progress:
        progress(f"{100 * land.mean():.1f} % land; choosing start and goal")
    ends = pick_endpoints(land, cell, start, goal, clearance)
    return coast_scenario(land, box, size, resolution, ends, sensing, name, sonar_range, depth)
