"""The read-out at a map point (`ViewState.probe`, set by a click with the Select tool):
the barrier h, the arrival time T_C and the distance d to the nearest known obstacle
there, on the map beside a cross-hair and in the panel.

Values are those of the node nearest to the point, from the latest frame that carries the
fields: h at the frame's time (moving obstacles included), T_C as the planner has it (a
lazy T_C is completed once for a new point, and again while the T_C layer is shown), d
from the obstacle cells the planner knows (the distance its fields are built from, to
within half a cell).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from server.live import render
from server.live.layers import Z_VEH, ViewState, pixel_m
from server.live.layers.palette import look, palette
from server.session.frame import Frame

Z_PROBE = Z_VEH + 0.1
REFRESH_S = 1.0  # while playing, the values are refreshed at most this often


def _fmt(v: float | None, unit: str = "", fmt: str = ".2f") -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:{fmt}}{unit}"


class Distances:
    """Distance (m) from a point to the nearest known obstacle node, the tree kept while
    the known cells are the same."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._tree = None  # a scipy cKDTree of the known cells (scipy: imported here)

    def at(self, fr: Frame, x: float, y: float) -> float | None:
        known = fr.field.known
        key = (fr.world_version, fr.run_version, fr.known_version, known.shape)
        if key != self._key:
            cells = np.argwhere(known)
            res = fr.scenario.map.resolution
            from scipy.spatial import cKDTree  # not before the server answers

            self._tree = cKDTree(cells[:, ::-1] * res) if len(cells) else None
            self._key = key
        if self._tree is None:
            return None
        return float(self._tree.query((x, y))[0])


class ProbeLayer:
    def __init__(self, scene, state: ViewState, on_text: Callable[[str], None],
                 clock=None):
        import time

        self.scene, self.state, self._on_text = scene, state, on_text
        self._clock = clock or time.perf_counter
        self._nodes: list = []
        self._point: tuple[float, float] | None = None  # drawn at
        self._drawn: tuple | None = None  # (point, text, look) on the map
        self._time = -math.inf  # values last taken
        self._tc: tuple[float | None, float] | None = None  # (T_C, its frame's t)
        self.values: dict[str, float | None] | None = None  # h, t_c, d, t (tests)
        self._dist = Distances()

    def _due(self) -> bool:
        return self.state.probe is not None and (
            self.state.probe != self._point or self._clock() - self._time >= REFRESH_S)

    def wants_field(self, fr: Frame | None) -> bool:
        return self._due()

    def wants_arrival(self) -> bool:
        """T_C for a new point (a lazy T_C is completed for it once)."""
        return self.state.probe is not None and self.state.probe != self._point

    def update(self, fr: Frame) -> bool:
        p = self.state.probe
        if p is None:
            if self._point is None and self._drawn is None:
                return False
            self._clear()
            self._point = self._drawn = self.values = None
            self._on_text("")
            return True
        if self._due() and fr.field is not None:
            self._take(fr, p)
        if self.values is None or self._point != p:
            return False
        v = self.values
        text = (f"h {_fmt(v['h'], fmt='.3f')} · T_C {_fmt(v['t_c'], ' m', '.1f')} · "
                f"d {_fmt(v['d'], ' m')}")
        key = (p, text, look(self.state), pixel_m(fr, self.state))
        if key == self._drawn:
            return False
        self._drawn = key
        self._draw(fr, p, text)
        return True

    def _take(self, fr: Frame, p: tuple[float, float]) -> None:
        """The values at p from this frame's fields."""
        f, res = fr.field, fr.scenario.map.resolution
        ny, nx = f.barrier.shape
        iy = min(max(int(round(p[1] / res)), 0), ny - 1)
        ix = min(max(int(round(p[0] / res)), 0), nx - 1)
        if p != self._point:
            self._tc = None
        if f.arrival_time is not None:
            self._tc = (float(f.arrival_time[iy, ix]), f.t)
        tc = self._tc[0] if self._tc is not None else None
        self.values = {"h": float(f.barrier[iy, ix]), "t_c": tc,
                       "d": self._dist.at(fr, ix * res, iy * res), "t": f.t,
                       "t_c_t": self._tc[1] if self._tc is not None else None}
        self._point, self._time = p, self._clock()
        tc_note = "" if self._tc is None or abs(self._tc[1] - f.t) < 1e-9 else \
            f" (T_C at t = {self._tc[1]:.1f} s)"
        d_note = "no known obstacle" if self.values["d"] is None else \
            "to the nearest known obstacle"
        self._on_text(
            f"**Read-out at ({p[0]:.1f}, {p[1]:.1f}) m**, t = {f.t:.1f} s{tc_note}: "
            f"barrier **h = {_fmt(self.values['h'], fmt='.3f')}** (d_clip "
            f"{_fmt(f.d_clip, ' m')}), arrival **T_C = {_fmt(tc, ' m', '.1f')}**, "
            f"**d = {_fmt(self.values['d'], ' m')}** ({d_note}). Click elsewhere to move "
            "it (Select tool).")

    def _clear(self) -> None:
        for h in self._nodes:
            h.remove()
        self._nodes = []

    def _draw(self, fr: Frame, p: tuple[float, float], text: str) -> None:
        self._clear()
        pal, scale = palette(self.state), self.state.label_scale
        r = 6.0 * pixel_m(fr, self.state) * scale  # a cross-hair of ~6 px (at 1x)
        x, y, z = p[0], p[1], Z_PROBE
        cross = np.array([[[x - r, y, z], [x + r, y, z]], [[x, y - r, z], [x, y + r, z]]],
                         np.float32)
        ring = render.ring_segments(0.6 * r, n=16, z=z) + np.array([x, y, 0], np.float32)
        self._nodes.append(self.scene.add_line_segments(
            "/probe/mark", np.concatenate([cross, ring]), (0, 0, 0),
            thickness=2.0 * pal.line_scale, thickness_units="screen"))
        self._nodes.append(self.scene.add_label(
            "/probe/label", text, position=(x + 1.2 * r, y + 1.2 * r, z),
            font_screen_scale=0.9 * scale, anchor="bottom-left"))
