"""The 3D runs layer: each run's vehicle (a box along its heading, at its height), its
trail and, for the main run, the predicted horizon, all in 3D, and the main vehicle's
sonar volume (the wireframe of `geometry.sonar_wireframe`) around it.

Sent only when it changed: a pose when the vehicle moved about a pixel (a 600th of the
map), the trail when a step added to it (thinned to that tolerance, at most 5 times a
second), the horizon when a new plan arrives, the sonar's wireframe once per world and
then only its position.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from server.live import render
from server.live.layers import ViewState, drawn_pose
from server.live.layers.palette import palette
from server.live.layers3d import geometry as g3
from server.session.frame import Frame, RunFrame

TRAIL_PERIOD_S = 0.2  # the trail is re-sent at most this often


def run_points(r: RunFrame) -> np.ndarray:
    """The run's trail (n, 3): its (x, y) with its heights."""
    z = r.trail_z if r.trail_z is not None else np.zeros(len(r.trail))
    return np.column_stack([r.trail, z[:len(r.trail)]])


def plan_points(r: RunFrame) -> np.ndarray | None:
    """The run's predicted horizon (p + 1, 3), None before its first step."""
    if r.predicted is None:
        return None
    z = r.predicted_z if r.predicted_z is not None else np.zeros(len(r.predicted))
    return np.column_stack([r.predicted, z])


class RunsLayer3D:
    def __init__(self, scene, state: ViewState, clock=time.perf_counter):
        self.scene, self.state = scene, state
        self._clock = clock
        self._version: tuple | None = None
        self._runs: list[dict[str, Any]] = []
        self._sonar = None
        self._sonar_key: tuple | None = None
        self._sonar_pos: tuple | None = None
        self._trail_time = 0.0

    def update(self, fr: Frame) -> bool:
        sent = False
        key = (fr.run_version, fr.world_version)
        if key != self._version:
            self._build(fr)
            self._version = key
            sent = True
        px = max(fr.scenario.map.width, fr.scenario.map.height) / 600.0
        now = self._clock()
        trail_due = now - self._trail_time >= TRAIL_PERIOD_S
        for j, (r, d) in enumerate(zip(fr.runs, self._runs, strict=False)):
            x, y, psi = drawn_pose(fr, r)
            pose = (x, y, r.z if r.z is not None else 0.0, psi)
            if d["pose"] is None or math.dist(pose[:3], d["pose"][:3]) >= px or \
                    abs(pose[3] - d["pose"][3]) > 0.02:
                d["veh"].position = pose[:3]
                d["veh"].wxyz = render.yaw_wxyz(psi)
                d["pose"] = pose
                sent = True
            if trail_due and len(r.trail) != d["n"] and self.state.show_trail:
                pts = g3.thin(run_points(r), px)
                d["trail"].points = g3.polyline3(pts) if len(pts) > 1 else \
                    np.zeros((1, 2, 3), np.float32)
                d["n"] = len(r.trail)
                self._trail_time = now
                sent = True
            if d["trail"].visible != self.state.show_trail:
                d["trail"].visible = self.state.show_trail
                sent = True
            if j == 0:
                sent = self._plan(r, d) or sent
        return self._move_sonar(fr, px) or sent

    def _plan(self, r: RunFrame, d: dict[str, Any]) -> bool:
        plan = plan_points(r)
        want = self.state.show_predicted and plan is not None
        sent = False
        if plan is not None and (d["plan_k"] != r.k):
            d["plan"].points = g3.polyline3(plan)
            d["plan_k"] = r.k
            sent = True
        if d["plan"].visible != want:
            d["plan"].visible = want
            sent = True
        return sent

    def _build(self, fr: Frame) -> None:
        for d in self._runs:
            for k in ("veh", "trail", "plan"):
                d[k].remove()
        if self._sonar is not None:
            self._sonar.remove()
            self._sonar = None
        pal = palette(self.state)
        sc = fr.scenario
        L = 3.5 * max(sc.map.width, sc.map.height) / 100.0
        root = f"/r3/{fr.run_version}-{fr.world_version}"
        self._runs = []
        for j in range(len(fr.runs)):
            colour = pal.run(j)
            veh = self.scene.add_box(f"{root}/veh{j}", colour, (L, 0.45 * L, 0.3 * L),
                                     cast_shadow=False, receive_shadow=False)
            empty = np.zeros((1, 2, 3), np.float32)
            trail = self.scene.add_line_segments(f"{root}/trail{j}", empty, colour,
                                                 thickness=3.0, thickness_units="screen")
            plan = self.scene.add_line_segments(f"{root}/plan{j}", empty, pal.plan,
                                                thickness=3.0, thickness_units="screen",
                                                visible=False)
            self._runs.append({"veh": veh, "trail": trail, "plan": plan, "pose": None,
                               "n": -1, "plan_k": -1})
        sens = sc.sensing
        ap = math.pi / 2 if sens.vertical_aperture is None else sens.vertical_aperture
        self._sonar = self.scene.add_line_segments(
            f"{root}/sonar", g3.sonar_wireframe(sens.sonar_range, ap), (90, 200, 230),
            thickness=1.5, thickness_units="screen", visible=self.state.show_sonar)
        self._sonar_pos = None
        self._trail_time = 0.0

    def _move_sonar(self, fr: Frame, px: float) -> bool:
        if self._sonar is None:
            return False
        sent = False
        x, y, _ = drawn_pose(fr, fr.main)
        p = (x, y, fr.main.z if fr.main.z is not None else 0.0)
        if self._sonar_pos is None or math.dist(p, self._sonar_pos) >= px:
            self._sonar.position = p
            self._sonar_pos = p
            sent = True
        if self._sonar.visible != self.state.show_sonar:
            self._sonar.visible = self.state.show_sonar
            sent = True
        return sent
