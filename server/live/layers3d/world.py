"""The 3D world layer: the seabed mesh, the obstacles as solid prisms (moving ones
carried along with their velocity, a vertical part included; the selected one yellow),
the start and the goal
as balls at their heights with a line up to the surface, and the water's box.

The seabed and the obstacles are sent once per world (a new world version); a moving
obstacle's pose when it moved about a pixel (a 600th of the map).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.world.geometry import obstacle_geometry
from planner.world.seabed import cached_seabed
from server.live.layers import ViewState, drawn_time
from server.live.layers.palette import palette
from server.live.layers3d import geometry as g3
from server.session.frame import Frame

SEABED = (176, 150, 108)  # sand
BOX = (60, 90, 120)  # the water's edges
# three.js's toon material: shaded in 3 bands, a fraction of the standard (physically
# based) material's cost per pixel in a software-rendered page (bench_live --layers)
MATERIAL = "toon5"


def marker_radius(sc) -> float:
    """The start's and the goal's balls: 1.2 m on a 100 m map."""
    return 1.2 * max(sc.map.width, sc.map.height) / 100.0


class WorldLayer3D:
    def __init__(self, scene, state: ViewState):
        self.scene, self.state = scene, state
        self._version: int | None = None
        self._nodes: list[Any] = []
        self._movers: list[tuple[Any, tuple[float, float, float]]] = []
        self._mover_t = -1.0
        self._solids: dict[int, tuple[Any, tuple[int, int, int]]] = {}  # index: node, colour
        self._selected: int | None = None
        self.seabed_faces = 0  # triangles of the seabed mesh sent (for the bench)

    def update(self, fr: Frame) -> bool:
        sent = False
        if fr.world_version != self._version:
            self._draw(fr)
            self._version = fr.world_version
            self._selected = None
            sent = True
        if self.state.selected != self._selected:  # the selected obstacle in yellow
            for i in (self._selected, self.state.selected):
                if i in self._solids:
                    node, colour = self._solids[i]
                    node.color = palette(self.state).selected if i == self.state.selected \
                        else colour
            self._selected = self.state.selected
            sent = True
        return self._move(fr) or sent

    def _draw(self, fr: Frame) -> None:
        for h in self._nodes:
            h.remove()
        self._nodes, self._movers, self._solids = [], [], {}
        sc = fr.scenario
        m, d = sc.map, sc.map.depth
        pal = palette(self.state)
        root = f"/w3/{fr.world_version}"  # fresh names: nothing of the last world lingers
        bed = cached_seabed(sc.seabed, m.width, m.height, d.bottom, d.top)
        v, f = g3.seabed_mesh(bed, m.width, m.height, m.resolution, d.bottom)
        self.seabed_faces = len(f)
        self._nodes.append(self.scene.add_mesh_simple(
            f"{root}/seabed", v, f, color=SEABED, material=MATERIAL, cast_shadow=False,
            receive_shadow=False))
        for i, obs in enumerate(sc.obstacles):
            geom = obstacle_geometry(obs)
            if geom.is_empty:
                continue
            z0, z1 = g3.obstacle_extent(obs, d.bottom, d.top)
            pv, pf = g3.prism_mesh(geom, z0, z1)
            if len(pf) == 0:
                continue
            moving = obs.kind != "raster" and obs.moving
            colour = pal.moving if moving else pal.static
            node = self.scene.add_mesh_simple(
                f"{root}/obstacle/{i}", pv, pf, color=colour, side="double",
                material=MATERIAL, cast_shadow=False, receive_shadow=False)
            self._nodes.append(node)
            self._solids[i] = (node, colour)
            if moving:
                vel = tuple(obs.velocity) + (0.0,) * (3 - len(obs.velocity))
                self._movers.append((node, (float(vel[0]), float(vel[1]), float(vel[2]))))
        r = marker_radius(sc)
        for name, p, colour in (("start", sc.start, pal.start), ("goal", sc.goal, pal.goal)):
            z = float(p.z if p.z is not None else (d.bottom + d.top) / 2)
            self._nodes.append(self.scene.add_icosphere(
                f"{root}/{name}", r, colour, subdivisions=2, position=(p.x, p.y, z),
                cast_shadow=False, receive_shadow=False))
            self._nodes.append(self.scene.add_line_segments(
                f"{root}/{name}-mast", np.array([[[p.x, p.y, z], [p.x, p.y, d.top]]],
                                                np.float32), colour, thickness=2.0,
                thickness_units="screen"))
        self._nodes.append(self.scene.add_line_segments(
            f"{root}/box", box_edges(m.width, m.height, d.bottom, d.top), BOX,
            thickness=1.5, thickness_units="screen"))
        self._mover_t = -1.0

    def _move(self, fr: Frame) -> bool:
        if not self._movers:
            return False
        t = drawn_time(fr)
        vmax = max(math.sqrt(sum(c * c for c in v)) for _, v in self._movers)
        px = max(fr.scenario.map.width, fr.scenario.map.height) / 600.0
        if self._mover_t >= 0 and abs(t - self._mover_t) * vmax < px:
            return False
        for node, (vx, vy, vz) in self._movers:
            node.position = (vx * t, vy * t, vz * t)
        self._mover_t = t
        return True


def box_edges(w: float, h: float, bottom: float, top: float) -> np.ndarray:
    """The 12 edges of the water's box (12, 2, 3)."""
    c = np.array([[x, y, z] for z in (bottom, top) for y in (0.0, h) for x in (0.0, w)],
                 np.float32)
    pairs = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
             (0, 4), (1, 5), (2, 6), (3, 7)]
    return np.stack([c[[a for a, _ in pairs]], c[[b for _, b in pairs]]], axis=1)
