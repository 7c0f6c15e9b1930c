"""True obstacle geometry (shapely): exact clearance and collision checks.

The fields live on a grid; metrics and collision checks use these exact shapes.
Moving obstacles move rigidly: their shape at time t is the shape at t = 0 translated
by velocity * t.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box
from shapely.strtree import STRtree


class Scenario(Protocol):
    """What geometry reads of a scenario (planner.contract.scenario.Scenario, which imports this
    module to check its start and goal: geometry stays below the file model)."""

    @property
    def obstacles(self) -> Sequence[Any]: ...

CIRCLE_SEGMENTS = 64  # quad_segs=16: polygon error below 0.2 % of the radius


def raster_geometry(origin: tuple[float, float], cell: float, rows: list[str]):
    """Union of the blocked cells; rows[0] is the top row (largest y)."""
    n = len(rows)
    boxes = []
    for k, row in enumerate(rows):
        y0 = origin[1] + (n - 1 - k) * cell
        c = 0
        width = len(row)
        while c < width:
            if row[c] in "#@":
                start = c
                while c < width and row[c] in "#@":
                    c += 1
                boxes.append(box(origin[0] + start * cell, y0, origin[0] + c * cell, y0 + cell))
            else:
                c += 1
    if not boxes:
        return shapely.GeometryCollection()
    return shapely.union_all(boxes)


def obstacle_geometry(obs, t: float = 0.0):
    """Shapely geometry of one scenario obstacle at time t (seconds)."""
    if obs.kind == "raster":
        return raster_geometry(tuple(obs.origin), obs.cell, obs.rows)
    dx, dy = (0.0, 0.0)
    if getattr(obs, "velocity", None) is not None:
        dx, dy = obs.velocity[0] * t, obs.velocity[1] * t
    if obs.kind == "circle":
        return Point(obs.center[0] + dx, obs.center[1] + dy).buffer(obs.radius, quad_segs=16)
    return Polygon([(p[0] + dx, p[1] + dy) for p in obs.points])


def _boundary_segments(geom) -> np.ndarray:
    """All boundary edges of a (multi)polygon as an (n, 2, 2) array."""
    segs = []
    for ring in shapely.get_rings(shapely.get_parts(geom)):
        c = np.asarray(ring.coords)
        segs.append(np.stack([c[:-1], c[1:]], axis=1))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 2))


@dataclass
class StaticGeometry:
    """The static obstacles of a scenario: union, parts and a segment index."""

    parts: list  # geometry of each static obstacle, in scenario order
    indices: list[int]  # scenario index of each part
    union: object
    _tree: STRtree | None
    _segments: object

    @classmethod
    def build(cls, geoms: list, indices: list[int]) -> StaticGeometry:
        union = shapely.union_all(geoms) if geoms else shapely.GeometryCollection()
        shapely.prepare(union)
        segs = _boundary_segments(union) if not union.is_empty else np.zeros((0, 2, 2))
        lines = shapely.linestrings(segs) if len(segs) else None
        tree = STRtree(lines) if lines is not None else None
        return cls(geoms, indices, union, tree, lines)

    @property
    def empty(self) -> bool:
        return self._tree is None

    def hit_index(self, x: float, y: float) -> int | None:
        """Scenario index of the obstacle whose interior holds (x, y), or None."""
        if self.empty or not shapely.contains_xy(self.union, x, y):
            return None
        for g, i in zip(self.parts, self.indices, strict=True):
            if shapely.contains_xy(g, x, y):
                return i
        return None

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where a point lies strictly inside an obstacle (a collision)."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        if self.empty:
            return np.zeros(x.shape, bool)
        return shapely.contains_xy(self.union, x, y)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where a point lies inside or on an obstacle."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        if self.empty:
            return np.zeros(x.shape, bool)
        return shapely.intersects_xy(self.union, x, y)

    def boundary_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unsigned exact distance from each point to the obstacle boundaries (m)."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        if self.empty:
            return np.full(x.shape, np.inf)
        pts = shapely.points(x.ravel(), y.ravel())
        idx, dist = self._tree.query_nearest(pts, return_distance=True, all_matches=False)
        out = np.empty(pts.shape[0])
        out[idx[0]] = dist
        return out.reshape(x.shape)

    def signed_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Exact signed distance: positive in water, negative inside obstacles (m)."""
        d = self.boundary_distance(x, y)
        return np.where(self.contains(x, y), -d, d)

    def segment_coords(self) -> np.ndarray:
        """The boundary segments as an (n, 4) array of (x0, y0, x1, y1), in index order."""
        if self.empty:
            return np.zeros((0, 4))
        return np.ascontiguousarray(shapely.get_coordinates(self._segments).reshape(-1, 4))

    def segments_within(self, x: float, y: float, distance: float) -> np.ndarray:
        """Indices (ascending) of the boundary segments within `distance` of (x, y)."""
        if self.empty:
            return np.zeros(0, np.int64)
        idx = self._tree.query(shapely.points(x, y), predicate="dwithin", distance=distance)
        return np.sort(idx).astype(np.int64)

    def polyline_distance(self, xy: np.ndarray) -> float:
        """Exact distance from a polyline (n, 2) to the nearest obstacle boundary (m)."""
        if self.empty:
            return float("inf")
        if len(xy) == 1:
            return float(self.boundary_distance(xy[:1, 0], xy[:1, 1])[0])
        _, dist = self._tree.query_nearest(
            shapely.linestrings(xy), return_distance=True, all_matches=False
        )
        return float(dist[0])

    def segment_distance(self, xy: np.ndarray) -> np.ndarray:
        """Exact distance from each segment of a polyline (n, 2) to the obstacles (n-1,)."""
        if self.empty or len(xy) < 2:
            return np.full(max(len(xy) - 1, 0), np.inf)
        lines = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))
        return shapely.distance(lines, self.union)


def static_union(scenario: Scenario) -> StaticGeometry:
    geoms, idx = [], []
    for i, obs in enumerate(scenario.obstacles):
        if obs.kind == "raster" or not obs.moving:
            g = obstacle_geometry(obs)
            if not g.is_empty:
                geoms.append(g)
                idx.append(i)
    return StaticGeometry.build(geoms, idx)


@dataclass(frozen=True)
class MovingObstacle:
    """A rigid obstacle moving at constant velocity; its shape at t = 0 and velocity."""

    index: int  # index in the scenario's obstacle list
    shape0: object  # shapely geometry at t = 0
    velocity: tuple[float, float]
    circle: tuple[float, float, float] | None  # (cx, cy, radius) when a circle
    estimate: Any = None  # planner.sensing.tracking.Estimate for a tracked (estimated) obstacle

    def offset(self, t: float | np.ndarray) -> tuple:
        return self.velocity[0] * np.asarray(t), self.velocity[1] * np.asarray(t)

    def at(self, t: float):
        import shapely.affinity

        return shapely.affinity.translate(self.shape0, *map(float, self.offset(t)))

    def signed_distance(self, x: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Exact signed distance to this obstacle at times t (one per point)."""
        x, y, t = (np.asarray(a, float) for a in (x, y, t))
        if not x.shape == y.shape == t.shape:
            x, y, t = np.broadcast_arrays(x, y, t)
        ox, oy = self.offset(t)
        px, py = x - ox, y - oy  # the point in the obstacle's t = 0 frame
        if self.circle is not None:
            cx, cy, rad = self.circle
            return np.hypot(px - cx, py - cy) - rad
        pts = shapely.points(px.ravel(), py.ravel())
        d = shapely.distance(pts, self.shape0.exterior).reshape(x.shape)
        inside = shapely.intersects_xy(self.shape0, px, py)
        return np.where(inside, -d, d)


def moving_obstacles(scenario: Scenario) -> list[MovingObstacle]:
    out = []
    for i, obs in enumerate(scenario.obstacles):
        if obs.kind != "raster" and obs.moving:
            circ = (obs.center[0], obs.center[1], obs.radius) if obs.kind == "circle" else None
            g = obstacle_geometry(obs)
            shapely.prepare(g)
            out.append(MovingObstacle(i, g, (obs.velocity[0], obs.velocity[1]), circ))
    return out


def grow_static(geometry: StaticGeometry, radius: float) -> StaticGeometry:
    """The static obstacles grown by `radius` metres (the configuration space of a disc
    hull); the same object when radius is 0."""
    if radius <= 0 or geometry.empty:
        return geometry
    return StaticGeometry.build([g.buffer(radius, quad_segs=16) for g in geometry.parts],
                                list(geometry.indices))


def grow_moving(obstacle: MovingObstacle, radius: float) -> MovingObstacle:
    """A moving obstacle grown by `radius` metres (a circle stays a circle)."""
    if radius <= 0:
        return obstacle
    g = obstacle.shape0.buffer(radius, quad_segs=16)
    shapely.prepare(g)
    circ = obstacle.circle
    if circ is not None:
        circ = (circ[0], circ[1], circ[2] + radius)
    return dataclasses.replace(obstacle, shape0=g, circle=circ)
