"""The runs layer: each run's vehicle, trail, predicted horizon, name label and, after a
collision, a marker where it hit.

Only what changed is sent: a pose when the vehicle moved about a pixel, the trail in
chunks (the last chunk grows, earlier ones are never re-sent), the predicted horizon when
a new plan arrives. Runs are told apart when their paths coincide: run j is drawn
thinner and above run j - 1, so identical paths show as nested stripes; run 1's vehicle
(the main planner's) is drawn on top, each next run's larger and below it, so that
coinciding vehicles show as rims around run 1's, never over it. The name labels are
stacked by run, each moved up past the ones below it where they would overlap on screen.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from server.live import render
from server.live.layers import (
    Z_LINE,
    Z_MARK,
    Z_VEH,
    ViewState,
    draw_tol,
    drawn_pose,
    pixel_m,
)
from server.live.layers.palette import look, palette
from server.live.layers.world import map_size
from server.session.frame import Frame, RunFrame

CHUNK = 200  # trail points per line-segments node
TRAIL_PERIOD_S = 0.2  # the trail is extended at most this often
LABEL_PX = 18.0  # a run label's height on screen at label scale 1 (pixels), with a gap
CHAR_PX = 8.0  # ... and the width of one of its characters


class RunsLayer:
    def __init__(self, scene, state: ViewState, clock=None):
        self.scene, self.state = scene, state
        self._version = -1
        self._runs: list[dict[str, Any]] = []
        self._shown: tuple | None = None
        import time

        self._clock = clock or time.perf_counter
        self._trail_time = 0.0
        self._tol = 0.0  # how far the drawn trail and plan may stray (`draw_tol`)
        self._look: tuple | None = None  # presenter mode's colours and sizes drawn

    def update(self, fr: Frame) -> bool:
        sent = False
        tol = draw_tol(fr, self.state)
        if fr.run_version != self._version or tol != self._tol or \
                look(self.state) != self._look:  # finer when zoomed in; presenter mode
            self._tol, self._look = tol, look(self.state)
            self._build(fr)
            sent = True
        shown = (self.state.show_trail, self.state.show_predicted)
        for j, r in enumerate(fr.runs[:len(self._runs)]):
            sent |= self._update_run(fr, j, r, shown != self._shown)
        sent |= self._place_labels(fr)
        self._shown = shown
        now = self._clock()
        if self.state.show_trail and now - self._trail_time >= TRAIL_PERIOD_S:
            self._trail_time = now
            for j, r in enumerate(fr.runs[:len(self._runs)]):
                sent |= self._extend_trail(fr, j, r)
        return sent

    def _build(self, fr: Frame) -> None:
        for run in self._runs:
            for h in run["nodes"] + run["chunks"]:
                h.remove()
        self._runs = []
        size = map_size(fr.scenario)
        n = len(fr.runs)
        pal = palette(self.state)
        lw = pal.line_scale
        for j, r in enumerate(fr.runs):
            col = pal.run(j)
            # run 1's vehicle (the main planner's) on top, each next one larger and below:
            # where they coincide, the others show as rims around it
            v, f = render.vehicle_mesh(3.0 * size * (1.0 + 0.4 * j), z=Z_VEH - 0.001 * j)
            veh = self.scene.add_mesh_simple(f"/run{j}/vehicle", v, f, color=col,
                                             position=(r.x, r.y, 0.0),
                                             wxyz=render.yaw_wxyz(r.heading),
                                             cast_shadow=False, receive_shadow=False)
            pred = self.scene.add_line_segments(
                f"/run{j}/pred", np.zeros((1, 2, 3), np.float32),
                pal.plan if j == 0 else col, thickness=(2.0 + 2.0 * (n - j)) * lw,
                thickness_units="screen", visible=False)
            nodes = [veh, pred]
            label = None
            if n > 1:  # stacked above the vehicles, one line per run: never on top of another
                label = self.scene.add_label(
                    f"/run{j}/label", f"{j + 1}. {r.planner}", position=(r.x, r.y, Z_VEH),
                    anchor="bottom-left", font_screen_scale=0.9 * self.state.label_scale)
                nodes.append(label)
            self._runs.append({"veh": veh, "pred": pred, "label": label, "nodes": nodes,
                               "chunks": [], "trail_n": 0, "pose": None, "plan_k": -1,
                               "hit": None, "width": (2.0 + 2.5 * (n - 1 - j)) * lw,
                               "col": col, "label_xy": None,
                               "z": Z_LINE + 0.002 * j, "status": None})
        self._version = fr.run_version
        self._trail_time = 0.0

    def _update_run(self, fr: Frame, j: int, r: RunFrame, switches: bool) -> bool:
        h = self._runs[j]
        sent = False
        x, y, psi = drawn_pose(fr, r)
        last = h["pose"]
        if last is None or math.hypot(x - last[0], y - last[1]) >= pixel_m(fr, self.state) or \
                abs(psi - last[2]) > 0.01:
            h["veh"].position = (x, y, 0.0)
            h["veh"].wxyz = render.yaw_wxyz(psi)
            h["pose"] = (x, y, psi)
            sent = True
        # the plan is drawn only while the run goes: an ended run's plan would run on past
        # its collision or its goal
        going = r.status == "running" and r.predicted is not None
        if going and r.k != h["plan_k"]:
            h["pred"].points = render.polyline_segments(r.predicted, Z_MARK + 0.002 * j,
                                                        self._tol)
            h["plan_k"] = r.k
            sent = True
        vis = going and self.state.show_predicted
        if h["pred"].visible != vis:
            h["pred"].visible = vis
            sent = True
        if r.status != h["status"]:
            h["status"] = r.status
            if h["hit"] is not None:
                h["hit"].remove()
                h["hit"] = None
            if r.status == "collided":
                s = 2.0 * map_size(fr.scenario)
                xs = np.array([[[r.x - s, r.y - s, Z_VEH], [r.x + s, r.y + s, Z_VEH]],
                               [[r.x - s, r.y + s, Z_VEH], [r.x + s, r.y - s, Z_VEH]]],
                              np.float32)
                pal = palette(self.state)
                h["hit"] = self.scene.add_line_segments(
                    f"/run{j}/hit", xs, pal.hit, thickness=6.0 * pal.line_scale,
                    thickness_units="screen")
                h["nodes"].append(h["hit"])
            sent = True
        if switches:
            for c in h["chunks"]:
                c.visible = self.state.show_trail
            sent = True
        return sent

    def _place_labels(self, fr: Frame) -> bool:
        """Each run's name just above and right of its vehicle, run by run; a label that
        would overlap one already placed (on screen, at the tab's camera) goes up past
        it. Re-sent only when a label moved about a pixel."""
        runs = [(j, h) for j, h in enumerate(self._runs) if h["label"] is not None
                and h["pose"] is not None]
        if not runs:
            return False
        px = pixel_m(fr, self.state)  # metres per screen pixel at the tab's camera
        tall = LABEL_PX * self.state.label_scale * px
        size = map_size(fr.scenario)
        placed: list[tuple[float, float, float, float]] = []  # x0, y0, x1, y1
        sent = False
        for j, h in runs:
            x, y, _ = h["pose"]
            wide = CHAR_PX * self.state.label_scale * px * (len(fr.runs[j].planner) + 3)
            lx, ly = x + 2.5 * size, y + 2.0 * size
            for _ in range(len(placed) + 1):
                hit = [b for b in placed if lx < b[2] and lx + wide > b[0]
                       and ly < b[3] and ly + tall > b[1]]
                if not hit:
                    break
                ly = max(b[3] for b in hit)
            placed.append((lx, ly, lx + wide, ly + tall))
            old = h["label_xy"]
            if old is None or math.hypot(lx - old[0], ly - old[1]) >= px:
                h["label"].position = (lx, ly, Z_VEH)
                h["label_xy"] = (lx, ly)
                sent = True
        return sent

    def _extend_trail(self, fr: Frame, j: int, r: RunFrame) -> bool:
        h = self._runs[j]
        n = len(r.trail)
        if n == h["trail_n"] or n < 2:
            return False
        if n < h["trail_n"]:  # cannot happen within one run_version; start over
            for c in h["chunks"]:
                c.remove()
            h["chunks"], h["trail_n"] = [], 0
        first = (len(h["chunks"]) - 1) * CHUNK if h["chunks"] else 0
        while True:
            pts = r.trail[first:min(first + CHUNK + 1, n)]
            k = first // CHUNK
            if len(pts) >= 2:
                seg = render.polyline_segments(pts, h["z"], self._tol)
                if k < len(h["chunks"]):
                    h["chunks"][k].points = seg
                else:
                    h["chunks"].append(self.scene.add_line_segments(
                        f"/run{j}/trail/{k}", seg, h["col"], thickness=h["width"],
                        thickness_units="screen", visible=self.state.show_trail))
            if first + CHUNK + 1 >= n:
                break
            first += CHUNK
        h["trail_n"] = n
        return True
