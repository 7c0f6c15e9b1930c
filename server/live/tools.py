"""The World tab's tools, one class each, picked by the `Tool` enum.

A tool turns pointer events on the map into session intents: `click(x, y)` runs on the
tab's worker thread, `ground_drag(event)` on viser's event loop (it only draws the
preview and queues the edit). Drafts (a polygon in progress, a circle being sized, a brush
stroke) are drawn by the tool itself and never enter the session until committed.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Any

import numpy as np

from server.live import render
from server.live.layers import Z_MARK

# The view (server/live/view.py) imports this module, so it is typed here by name only.
ClientView = Any

DRAFT = (255, 120, 0)


class Tool(Enum):
    SELECT = "Select / drag"
    POLYGON = "Polygon"
    CIRCLE = "Circle"
    BRUSH = "Brush"
    ERASER = "Eraser"


def densify(points: list[tuple[float, float]], step: float) -> list[tuple[float, float]]:
    """Points along a polyline at most `step` apart (a fast drag leaves no gaps)."""
    out = [points[0]]
    for a, b in zip(points, points[1:], strict=False):
        n = max(1, int(math.dist(a, b) / max(step, 1e-6)))
        out.extend((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
                   for k in range(1, n + 1))
    return out


class BaseTool:
    hint = ""

    def __init__(self, view: ClientView):
        self.view = view

    def click(self, x: float, y: float) -> None:
        pass

    async def ground_drag(self, e) -> None:
        pass

    def cancel(self) -> None:
        self.view.editor.clear_draft()


class SelectTool(BaseTool):
    hint = ("Click an obstacle to select it (yellow); drag it to move it. Drag the start, "
            "its heading knob or the goal. A click also shows h, T_C and d at that point.")

    def click(self, x: float, y: float) -> None:
        v = self.view
        v.state.selected = v.editor.hit(x, y)
        v.state.probe = (round(x, 2), round(y, 2))  # the read-out (layers/probe.py)
        v.state.changed()
        v.panel.show_selection()


class PolygonTool(BaseTool):
    hint = ("Click the vertices in order; click the first vertex again or press *Close "
            "polygon*.")

    def __init__(self, view: ClientView):
        super().__init__(view)
        self.points: list[tuple[float, float]] = []

    def click(self, x: float, y: float) -> None:
        m = self.view.scenario.map
        snap = 0.025 * max(m.width, m.height)
        if len(self.points) >= 3 and math.dist(self.points[0], (x, y)) < snap:
            self.close()
            return
        self.points.append((x, y))
        self.view.editor.draw_polyline(self.points)

    def close(self) -> None:
        pts, self.points = list(self.points), []
        self.view.editor.clear_draft()
        if not pts:
            return
        why = render.simple_polygon(pts)
        if why is not None:
            self.view.notices.notify("Polygon refused", why, "red")
            return
        self.view.session.world.add_obstacle({"kind": "polygon", "points": [list(p) for p in pts]})

    def cancel(self) -> None:
        self.points = []
        super().cancel()


class CircleTool(BaseTool):
    hint = ("Click the centre, then a point on the rim; or press on the centre and drag out "
            "to the radius (the ring and its radius follow the pointer).")

    def __init__(self, view: ClientView):
        super().__init__(view)
        self.centre: tuple[float, float] | None = None

    def click(self, x: float, y: float) -> None:
        if self.centre is None:
            self.centre = (x, y)
            self.view.editor.draw_ring(self.centre, 0.01 * self.view.scenario.map.width, None)
            return
        c, self.centre = self.centre, None
        self.view.editor.clear_draft()
        self._add(c, math.dist(c, (x, y)))

    def _add(self, c: tuple[float, float], r: float) -> None:
        if r > 0:
            self.view.session.world.add_obstacle({"kind": "circle", "center": [c[0], c[1]],
                                            "radius": r})

    async def ground_drag(self, e) -> None:
        c = (e.start_position[0], e.start_position[1])
        r = math.dist(c, (e.end_position[0], e.end_position[1]))
        if e.phase != "end":
            self.view.editor.draw_ring(c, r, f"r = {r:.1f} m")
            return
        self.centre = None
        view = self.view
        view.submit(lambda: (view.editor.clear_draft(), self._add(c, r)))

    def cancel(self) -> None:
        self.centre = None
        super().cancel()


class BrushTool(BaseTool):
    hint = "Drag on the map to paint grid obstacles."
    erase = False

    def __init__(self, view: ClientView):
        super().__init__(view)
        self.stroke: list[tuple[float, float]] = []

    def click(self, x: float, y: float) -> None:
        self.view.session.world.paint([(x, y)], self.view.panel.brush_radius(), erase=self.erase)

    async def ground_drag(self, e) -> None:
        v = self.view
        if e.phase == "start" or not self.stroke:
            self.stroke = [(e.start_position[0], e.start_position[1])]
        self.stroke.append((e.end_position[0], e.end_position[1]))
        radius = v.panel.brush_radius()
        v.scene.add_line_segments(
            "/stroke", render.polyline_segments(np.asarray(self.stroke, np.float32), Z_MARK),
            (255, 255, 255) if self.erase else (40, 40, 50), thickness=2 * radius,
            thickness_units="world")
        if e.phase == "end":
            stroke, self.stroke = self.stroke, []
            dense = densify(stroke, radius / 2)

            def commit() -> None:
                try:
                    v.session.world.paint(dense, radius, erase=self.erase)
                finally:
                    v.scene.add_line_segments("/stroke", np.zeros((1, 2, 3), np.float32),
                                              (0, 0, 0), visible=False)
            v.submit(commit)


class EraserTool(BrushTool):
    hint = "Drag on the map to erase painted (grid) obstacles."
    erase = True


TOOLS: dict[Tool, type[BaseTool]] = {Tool.SELECT: SelectTool, Tool.POLYGON: PolygonTool,
                                     Tool.CIRCLE: CircleTool, Tool.BRUSH: BrushTool,
                                     Tool.ERASER: EraserTool}
