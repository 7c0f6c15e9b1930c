"""A 3D scenario prepared for simulation (issue 22): grid, seabed, geometry, raster,
movers, and the exact clearance of a step's motion (simulation.World's role in 3D).

`clearance(xyz, t)` is the hull's exact distance to every obstacle over the step's
simulation substeps (at most u_max sim_dt apart, 2 cm at the defaults): the full-height
obstacles' 2D union along the polyline itself (planner/world/clearance.py, as in 2D),
the seabed, the surface, the partial prisms and the movers at each substep's point and
time; a collision is a point strictly inside (the hull overlapping) any of them. The
depth clearance is the same to the seabed and the surface alone.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from planner.world.clearance import static_clearance
from planner.world.geometry import grow_moving
from planner.world.geometry3d import (
    Geometry3D,
    MovingPrism,
    build_geometry3d,
    grow_raster3d,
    moving_prisms,
    rasterise3d,
)
from planner.world.grid3d import Grid3D, Raster3D
from planner.world.seabed import Seabed, cached_seabed


def grow_prism(m: MovingPrism, radius: float) -> MovingPrism:
    """A moving prism grown by `radius`: its footprint and its height interval (a
    superset of the exact ball sum, which rounds the edges)."""
    if radius <= 0:
        return m
    return dataclasses.replace(m, plane=grow_moving(m.plane, radius),
                               z_min=m.z_min - radius, z_max=m.z_max + radius)


@dataclass
class World3D:
    """The true obstacles (`geometry`, `raster`, `movers`) and, grown by the hull
    radius, what the sonar reports and the fields are built on (`cspace`,
    `cspace_movers`; the same objects for the point vehicle)."""

    scenario: object
    grid: Grid3D
    seabed: Seabed
    geometry: Geometry3D
    raster: Raster3D
    movers: list
    hull: float = 0.0
    cspace: Raster3D | None = None
    cspace_movers: list | None = None

    def __post_init__(self) -> None:
        if self.cspace is None:
            self.cspace = self.raster
        if self.cspace_movers is None:
            self.cspace_movers = self.movers
        self._full = static_clearance(self.geometry.full)
        self._prev = np.array([0.0, 0.0, 0.0, np.inf])  # the seabed's last measured point
        self._boxes = [(*p.shape.bounds, p.z_min, p.z_max) for p in self.geometry.partial]

    @classmethod
    def build(cls, scenario) -> World3D:
        m, d = scenario.map, scenario.map.depth
        grid = Grid3D.for_map(m.width, m.height, m.resolution, d.bottom, d.top, d.resolution)
        seabed = cached_seabed(scenario.seabed, m.width, m.height, d.bottom, d.top)
        geometry = build_geometry3d(scenario.obstacles, seabed, d.top)
        raster = rasterise3d(geometry, grid)
        movers = moving_prisms(scenario)
        hull = scenario.vehicle.radius
        if hull <= 0:
            return cls(scenario, grid, seabed, geometry, raster, movers)
        return cls(scenario, grid, seabed, geometry, raster, movers, hull,
                   grow_raster3d(geometry, raster, hull),
                   [grow_prism(mv, hull) for mv in movers])

    def clearance(self, xyz: np.ndarray, t: np.ndarray) -> tuple[float, bool, float]:
        """(the hull's exact distance to the nearest obstacle over the points (n, 3) at
        times t, 0 on a collision; whether it collided; the same to the seabed and the
        surface alone)."""
        x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        g = self.geometry
        seabed = g.seabed.signed_distance(x, y, z, self._prev).min()  # a path, step by step
        depth = float(min(seabed, (g.top - z).min()))
        best, hit = depth, depth < 0
        if self._full is not None:
            d2, h2 = self._full.polyline(np.ascontiguousarray(xyz[:, :2]))
            best, hit = min(best, d2), hit or h2
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
        for p, (x0, y0, x1, y1, z0, z1) in zip(g.partial, self._boxes, strict=True):
            gap = np.maximum(np.maximum([x0 - hi[0], y0 - hi[1], z0 - hi[2]],
                                        [lo[0] - x1, lo[1] - y1, lo[2] - z1]), 0.0)
            if float(np.sqrt((gap * gap).sum())) >= best:  # its bounding box is farther
                continue
            d = float(p.signed_distance(x, y, z).min())
            best, hit = min(best, d), hit or d < 0
        for m in self.movers:
            d = float(m.signed_distance(x, y, z, t).min())
            best, hit = min(best, d), hit or d < 0
        best -= self.hull
        depth -= self.hull
        hit = hit or best < 0
        return (0.0 if hit else max(best, 0.0)), hit, max(depth, 0.0)

    def distance_to_goal(self, x: float, y: float, z: float) -> float:
        gl = self.scenario.goal
        return math.sqrt((x - gl.x) ** 2 + (y - gl.y) ** 2 + (z - gl.z) ** 2)
