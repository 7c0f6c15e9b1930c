"""The sonar layer: the ring of the sonar's range around the main vehicle (white; black in
presenter mode's palette), always at the vehicle's drawn pose (never at the map's
origin)."""

from __future__ import annotations

import math

from server.live import render
from server.live.layers import Z_LINE, ViewState, draw_tol, drawn_pose, pixel_m
from server.live.layers.palette import look, palette
from server.session.frame import Frame


class SonarLayer:
    def __init__(self, scene, state: ViewState):
        self.scene, self.state = scene, state
        self._ring = None
        self._range: tuple | None = None  # (range, drawing tolerance, look)
        self._pos: tuple[float, float] | None = None

    def update(self, fr: Frame) -> bool:
        sent = False
        rng = fr.scenario.sensing.sonar_range, draw_tol(fr, self.state), look(self.state)
        x, y, _ = drawn_pose(fr, fr.main)
        if self._ring is None or rng != self._range:
            if self._ring is not None:
                self._ring.remove()
            pal = palette(self.state)
            self._ring = self.scene.add_line_segments(
                "/sonar", render.ring_segments(rng[0], z=Z_LINE, tol=rng[1]), pal.sonar,
                thickness=3.0 * pal.line_scale, thickness_units="screen", position=(x, y, 0.0),
                visible=self.state.show_sonar)
            self._range, self._pos = rng, (x, y)
            sent = True
        if self._pos is None or math.dist(self._pos, (x, y)) >= pixel_m(fr, self.state):
            self._ring.position = (x, y, 0.0)
            self._pos = (x, y)
            sent = True
        if self._ring.visible != self.state.show_sonar:
            self._ring.visible = self.state.show_sonar
            sent = True
        return sent
