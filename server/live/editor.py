"""Editing the world with the mouse: the current tool, what a click or a drag on the map
does, the drafts (a polygon in progress, a circle being sized) and dragging obstacles,
the start, its heading knob and the goal."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import viser

from planner.world.geometry import obstacle_geometry
from server.live import render
from server.live.layers import Z_MARK, draw_tol
from server.live.layers.world import knob_xy
from server.live.tools import DRAFT, TOOLS, Tool

# The view (server/live/view.py) owns the editor, so it is typed here by name only.
ClientView = Any


class MapEditor:
    def __init__(self, view: ClientView):
        self.view = view
        self.tool = TOOLS[Tool.SELECT](view)
        self._drag: dict[str, Any] = {}

    # -- tools ----------------------------------------------------------------------------
    def set_tool(self, tool: Tool) -> None:
        self.tool.cancel()
        self.tool = TOOLS[tool](self.view)
        self.view.panel.tool_hint.content = self.tool.hint

    def click(self, x: float, y: float) -> None:
        m = self.view.scenario.map
        if 0 <= x <= m.width and 0 <= y <= m.height:
            self.tool.click(x, y)

    def hit(self, x: float, y: float) -> int | None:
        """The topmost polygon or circle within ~1 % of the map of (x, y), where it is now."""
        from shapely.geometry import Point

        fr = self.view.last_frame
        sc, t, p = fr.scenario, fr.main.t, Point(x, y)
        tol = 0.01 * max(sc.map.width, sc.map.height)
        for i in range(len(sc.obstacles) - 1, -1, -1):
            o = sc.obstacles[i]
            if o.kind != "raster" and obstacle_geometry(o, t).distance(p) <= tol:
                return i
        return None

    # -- drafts ---------------------------------------------------------------------------
    def draw_polyline(self, pts: list[tuple[float, float]]) -> None:
        scene = self.view.scene
        a = np.asarray(pts, float).reshape(-1, 2)
        scene.add_line_segments("/draft", render.polyline_segments(a, Z_MARK), DRAFT,
                                thickness=3.0, thickness_units="screen")
        scene.add_point_cloud(
            "/draft_pts", np.column_stack([a, np.full(len(a), Z_MARK)]).astype(np.float32),
            colors=DRAFT, point_size=0.012 * self.view.scenario.map.width,
            point_shape="circle")

    def draw_ring(self, c: tuple[float, float], r: float, label: str | None) -> None:
        v = self.view
        v.scene.add_line_segments("/draft", render.ring_segments(
            max(r, 1e-3), z=Z_MARK, tol=draw_tol(v.last_frame, v.state))
            + np.array([c[0], c[1], 0], np.float32), DRAFT,
                                  thickness=3.0, thickness_units="screen")
        v.scene.add_label("/draft_label", label or "", position=(c[0] + r, c[1], Z_MARK),
                          visible=label is not None, anchor="center-left")

    def clear_draft(self) -> None:
        for name in ("/draft", "/draft_pts", "/draft_label"):
            self.view.scene.add_line_segments(name, np.zeros((1, 2, 3), np.float32), DRAFT,
                                              visible=False)

    # -- drags ----------------------------------------------------------------------------
    def obstacle_drag(self, index: int):
        v = self.view

        async def cb(e: viser.SceneNodeDragEvent) -> None:
            if not isinstance(self.tool, TOOLS[Tool.SELECT]):
                # a stroke or a circle may begin over an obstacle: the drag is the tool's
                await self.tool.ground_drag(e)
                return
            key = f"obst{index}"
            st = self._drag.setdefault(key, {"grab": e.start_position,
                                             "base": tuple(e.target.position)})
            dx = e.end_position[0] - st["grab"][0]
            dy = e.end_position[1] - st["grab"][1]
            bx, by, _ = st["base"]
            e.target.position = (bx + dx, by + dy, 0.0)
            if e.phase == "end":
                self._drag.pop(key, None)
                v.state.selected = index

                def commit() -> None:
                    before = v.session.frame().world_version
                    try:
                        v.session.world.move_obstacle(index, dx, dy)
                    finally:
                        if v.frame().world_version == before:  # refused: drawn back
                            e.target.position = (bx, by, 0.0)
                        v.panel.show_selection()
                v.submit(commit)
        return cb

    def marker_drag(self, which: str):
        v = self.view

        async def cb(e: viser.SceneNodeDragEvent) -> None:
            x, y = e.end_position[0], e.end_position[1]
            m = v.scenario.map
            x, y = min(max(x, 0.0), m.width), min(max(y, 0.0), m.height)
            e.target.position = (x, y, 0.0)
            if e.phase != "end":
                return
            s = v.session

            def commit() -> None:
                before = s.frame().world_version
                try:
                    if which == "start":
                        s.world.set_start(x, y)
                    elif which == "goal":
                        s.world.set_goal(x, y)
                    else:
                        st = v.scenario.start
                        s.world.set_start(st.x, st.y, math.atan2(y - st.y, x - st.x))
                finally:  # a refused drag is drawn back where it was
                    sc = v.frame().scenario
                    if sc is not None and v.last_frame.world_version == before:
                        st = sc.start
                        back = {"start": (st.x, st.y), "goal": (sc.goal.x, sc.goal.y),
                                "heading": knob_xy(sc, st.x, st.y, st.heading)}[which]
                        e.target.position = (back[0], back[1], 0.0)
                    if sc is not None and which == "heading":
                        v.panel.sync_start(sc)  # the panel's heading is the knob's
            v.submit(commit)
        return cb

    async def ground_drag(self, e: viser.SceneNodeDragEvent) -> None:
        await self.tool.ground_drag(e)
