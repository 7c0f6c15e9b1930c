"""The world layer: obstacles (numbered), moving obstacles' arrows and ghosts, the
selection, the start with its heading knob, the goal and the map's border."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import shapely.affinity

from planner.world.geometry import obstacle_geometry
from server.live import render
from server.live.layers import (
    Z_LINE,
    Z_MARK,
    Z_OBST,
    ViewState,
    draw_tol,
    drawn_time,
    pixel_m,
)
from server.live.layers.palette import look, palette
from server.session.frame import Frame

MAX_NUMBERS = 60  # obstacles numbered on the map (more would hide it)


def map_size(sc) -> float:
    """A length that scales marker sizes with the map (1 m on a 100 m map)."""
    return max(sc.map.width, sc.map.height) / 100.0


def knob_xy(sc, x: float, y: float, heading: float) -> tuple[float, float]:
    L = max(sc.map.width, sc.map.height) / 18.0
    return x + L * math.cos(heading), y + L * math.sin(heading)


class WorldLayer:
    def __init__(self, scene, state: ViewState,
                 obstacle_drag: Callable[[int], Callable], marker_drag: Callable[[str], Callable]):
        self.scene, self.state = scene, state
        self._obstacle_drag, self._marker_drag = obstacle_drag, marker_drag
        self._world: tuple | None = None  # (world version, drawing tolerance) drawn
        self._map_key: tuple | None = None
        self._meshes: dict[int, Any] = {}
        self._movers: dict[int, tuple[Any, list[Any], tuple[float, float]]] = {}
        self._selected: int | None = None
        self._sel_node = None
        self._numbers: list[Any] = []
        self._numbers_on: bool | None = None
        self._mover_t = -1.0
        self._draws = 0  # world drawings so far: each has its own node names (root)
        self._root: Any = None

    def update(self, fr: Frame) -> bool:
        sent = False
        # finer when zoomed in; in presenter mode's colours and label size
        world = (fr.world_version, draw_tol(fr, self.state), look(self.state))
        if world != self._world:
            self._draw(fr, world[1])
            self._world = world
            self._selected = None
            sent = True
        if self.state.selected != self._selected:
            self._select(fr, self.state.selected)
            sent = True
        if self.state.show_numbers != self._numbers_on:
            for h in self._numbers:
                h.visible = self.state.show_numbers
            self._numbers_on = self.state.show_numbers
            sent = True
        return self._move_movers(fr) or sent

    def _move_movers(self, fr: Frame) -> bool:
        """Moving obstacles drawn where they are at the frame's time (extrapolated between
        steps while playing), re-sent only when they moved about a pixel."""
        if not self._movers:
            return False
        t = drawn_time(fr)
        vmax = max(math.hypot(*v) for _, _, v in self._movers.values())
        px = pixel_m(fr, self.state)
        if abs(t - self._mover_t) * vmax < px and self._mover_t >= 0:
            return False
        self._mover_t = t
        for h, extra, (vx, vy) in self._movers.values():
            for node, (bx, by, bz) in [(h, (0.0, 0.0, 0.0)), *extra]:
                node.position = (bx + vx * t, by + vy * t, bz)
        return True

    def _clear(self) -> None:
        """Every node of the last drawing goes (removed with their root)."""
        if self._root is not None:
            self._root.remove()
            self._root = None
        self._meshes, self._movers, self._numbers = {}, {}, []
        self._sel_node = None
        self._mover_t = -1.0

    def _draw(self, fr: Frame, tol: float) -> None:
        sc, scene = fr.scenario, self.scene
        m = sc.map
        self._clear()
        # Each drawing names its nodes afresh (/world/<n>/...): a browser keeps a node's
        # pose across a re-add of the same name, so an obstacle just dragged (its mesh
        # moved by the drag) would be drawn moved twice once redrawn at its new place.
        self._draws += 1
        root = f"/world/{self._draws}"
        self._root = scene.add_frame(root, show_axes=False)
        pal, lw = palette(self.state), palette(self.state).line_scale
        if self._map_key != (m.width, m.height, pal.name):
            self._map_key = (m.width, m.height, pal.name)
            scene.add_line_segments("/border", render.polyline_segments(
                np.array([[0, 0], [m.width, 0], [m.width, m.height], [0, m.height], [0, 0]]),
                Z_LINE), pal.border, thickness=2.0 * lw, thickness_units="screen")
        size = map_size(sc)
        for i, o in enumerate(sc.obstacles):
            geom = obstacle_geometry(o)
            if geom.is_empty:  # e.g. a raster with every cell erased: nothing to draw
                continue
            c = geom.centroid
            label = None
            if i < MAX_NUMBERS:
                label = scene.add_label(
                    f"{root}/num/{i}", f"#{i}", position=(c.x, c.y, Z_MARK),
                    visible=self.state.show_numbers, font_size_mode="screen",
                    font_screen_scale=0.8 * self.state.label_scale, anchor="center-center")
                self._numbers.append(label)
            if o.kind == "raster":
                continue  # drawn in the ground image, cell by cell
            v, f = render.triangulate(geom)
            if len(f) == 0:
                continue
            v[:, 2] = Z_OBST
            moving = getattr(o, "moving", False)
            h = scene.add_mesh_simple(f"{root}/obst/{i}", v, f,
                                      color=pal.moving if moving else pal.static,
                                      opacity=pal.fill_opacity,
                                      cast_shadow=False, receive_shadow=False,
                                      side="front")  # faces point up (triangulate)
            scene.add_line_segments(  # a child of the mesh: removed and moved with it
                f"{root}/obst/{i}/outline", render.obstacle_outline(o, geom, Z_LINE, tol),
                pal.outline, thickness=1.5 * lw, thickness_units="screen")
            h.on_drag("left")(self._obstacle_drag(i))
            self._meshes[i] = h
            if moving:
                vx, vy = o.velocity
                arrow = scene.add_line_segments(
                    f"{root}/mover{i}/arrow",
                    render.arrow_segments(c.x, c.y, vx * 5, vy * 5, Z_MARK),
                    pal.mover_arrow, thickness=3.0 * lw, thickness_units="screen")
                ghosts = [render.obstacle_outline(
                    o, shapely.affinity.translate(geom, vx * tt, vy * tt), Z_LINE, tol)
                    for tt in np.linspace(fr.horizon_s / 4, fr.horizon_s, 4)]
                gh = scene.add_line_segments(f"{root}/mover{i}/ghosts", np.concatenate(ghosts),
                                             pal.ghosts, thickness=1.0 * lw,
                                             thickness_units="screen")
                extra = [(arrow, (0.0, 0.0, 0.0)), (gh, (0.0, 0.0, 0.0))]
                if label is not None:
                    extra.append((label, (c.x, c.y, Z_MARK)))
                self._movers[i] = (h, extra, (vx, vy))
        st, g = sc.start, sc.goal
        v, f = render.disc_mesh(1.2 * size, z=Z_MARK)
        start = scene.add_mesh_simple(f"{root}/start", v, f, color=pal.start,
                                      position=(st.x, st.y, 0.0), cast_shadow=False,
                                      receive_shadow=False)
        start.on_drag("left")(self._marker_drag("start"))
        kx, ky = knob_xy(sc, st.x, st.y, st.heading)
        scene.add_line_segments(
            f"{root}/start_line",
            render.polyline_segments(np.array([[st.x, st.y], [kx, ky]]), Z_MARK),
            pal.start_line, thickness=3.0 * lw, thickness_units="screen")
        v, f = render.disc_mesh(0.7 * size, z=Z_MARK)
        knob = scene.add_mesh_simple(f"{root}/start_knob", v, f, color=pal.knob,
                                     position=(kx, ky, 0.0), cast_shadow=False,
                                     receive_shadow=False)
        knob.on_drag("left")(self._marker_drag("heading"))
        r = max(g.tolerance, 1.2 * size)
        v, f = render.disc_mesh(r, z=Z_MARK)
        goal = scene.add_mesh_simple(f"{root}/goal", v, f, color=pal.goal, opacity=0.8,
                                     position=(g.x, g.y, 0.0), cast_shadow=False,
                                     receive_shadow=False)
        scene.add_line_segments(f"{root}/goal/ring",
                                render.ring_segments(r * 1.6, z=Z_MARK, tol=tol), pal.goal_ring,
                                thickness=2.0 * lw, thickness_units="screen")
        goal.on_drag("left")(self._marker_drag("goal"))

    def _select(self, fr: Frame, index: int | None) -> None:
        """A strong highlight: the mesh in opaque yellow and a thick yellow outline."""
        sc, pal = fr.scenario, palette(self.state)
        old = self._selected
        if old in self._meshes:
            moving = getattr(sc.obstacles[old], "moving", False) if old < len(sc.obstacles) \
                else False
            self._meshes[old].color = pal.moving if moving else pal.static
            self._meshes[old].opacity = pal.fill_opacity
        if self._sel_node is not None:
            self._sel_node.remove()
            self._sel_node = None
        if index is not None and index < len(sc.obstacles):
            if index in self._meshes:
                self._meshes[index].color = pal.selected
                self._meshes[index].opacity = 0.9
            geom = obstacle_geometry(sc.obstacles[index])
            root = self._root.name if self._root is not None else ""
            parent = f"{root}/obst/{index}" if index in self._meshes else root
            if geom.is_empty:
                self._selected = index
                return
            self._sel_node = self.scene.add_line_segments(
                f"{parent}/selected", render.obstacle_outline(
                    sc.obstacles[index], geom, Z_MARK, draw_tol(fr, self.state)), pal.selected,
                thickness=5.0 * pal.line_scale, thickness_units="screen")
        self._selected = index
