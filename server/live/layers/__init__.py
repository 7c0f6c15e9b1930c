"""The map's layers: each draws one part of a `Frame` on a tab's viser scene.

A layer's `update(frame) -> bool` sends only what changed since its last call and says
whether it sent anything; the render loop calls every layer once per tick inside one
`client.atomic()` batch. `ViewState` is what the tab's user chose (tool, selection,
switches); layers read it, tools and the panel change it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import ClassVar, Protocol

from server.live import render
from server.session.frame import Frame, RunFrame

Z_OBST, Z_LINE, Z_MARK, Z_VEH = 0.02, 0.05, 0.08, 0.12


class FieldKind(Enum):
    BARRIER = "barrier h"
    ARRIVAL = "arrival time t_c"
    NONE = "none"


@dataclass
class ViewState:
    """One tab's choices (changed by the panel and the tools, read by the layers)."""

    selected: int | None = None
    field: FieldKind = FieldKind.BARRIER
    show_predicted: bool = True
    show_sonar: bool = True
    show_trail: bool = True
    show_numbers: bool = True
    show_candidates: bool = False
    # presenter mode (server/live/presenter.py): the high-contrast palette, labels at
    # `label_scale`, the camera following the vehicle and zoomed in `zoom` times
    presenter: bool = False
    label_scale: float = 1.0
    follow_vehicle: bool = False
    zoom: float = 1.0
    probe: tuple[float, float] | None = None  # the map point of the h / T_C / d read-out
    # a point the inside-one-step view keeps in sight (the obstacle a rollout breaks)
    focus: tuple[float, float] | None = None
    version: int = 0  # bumped on every change, so layers redraw what depends on it

    # called on every change (the tab's render loop draws it at once, not a tick later);
    # a plain attribute, not a field: a follower copies the fields of its presenter's
    listener: ClassVar[Callable[[], None] | None] = None  # set on the instance

    def changed(self) -> None:
        self.version += 1
        if self.listener is not None:
            self.listener()


def drawn_pose(fr: Frame, r: RunFrame) -> tuple[float, float, float]:
    """The run's pose to draw: between planner steps, while playing at a real-time-ish
    speed, extrapolated along the heading (display only; numbers stay the step's)."""
    if not (fr.smooth and r.status == "running"):
        return r.x, r.y, r.heading
    d = min(fr.since_step * fr.speed, fr.planner_dt) * r.u
    return r.x + d * math.cos(r.heading), r.y + d * math.sin(r.heading), r.heading


def drawn_time(fr: Frame) -> float:
    """The main run's time to draw moving obstacles at: between planner steps, while
    playing at a real-time-ish speed, extrapolated (display only)."""
    m = fr.main
    ahead = min(fr.since_step * fr.speed, fr.planner_dt) if fr.smooth and \
        m.status == "running" else 0.0
    return m.t + ahead


def whole_span(fr: Frame) -> float:
    """The height (m) of map the default camera shows: all of it, with a margin."""
    m = fr.scenario.map
    return max(m.height, m.width / 1.25) * 1.06


def camera_view(fr: Frame, state: ViewState) -> tuple[float, float, float]:
    """Where the tab's camera looks (x, y) and the height (m) of map it shows: the whole
    map; in the inside-one-step view the vehicle's reach over the horizon (and the
    obstacle a rollout breaks, `state.focus`); zoomed `state.zoom` times, on the vehicle
    when following it (kept inside the map)."""
    m = fr.scenario.map
    if state.show_candidates:
        p = fr.params
        reach = p.get("horizon", 20) * p.get("dt", 0.1) * p.get("u_max", 2.0)
        span = max(3.0 * reach, 8.0)
        if state.focus is not None:
            far = max(abs(state.focus[0] - fr.main.x), abs(state.focus[1] - fr.main.y))
            span = max(span, 2.4 * far)
        return fr.main.x, fr.main.y, span
    whole = whole_span(fr)
    span = whole / max(state.zoom, 1.0)
    cx, cy = m.width / 2, m.height / 2
    if state.follow_vehicle:
        cx, cy, _ = drawn_pose(fr, fr.main)
    if span < whole:  # keep the view on the map: no empty margin beyond its edges
        half_w, half_h = 0.625 * span, 0.5 * span  # the canvas is about 1.25 : 1
        cx = min(max(cx, half_w), m.width - half_w) if m.width > 2 * half_w else m.width / 2
        cy = min(max(cy, half_h), m.height - half_h) if m.height > 2 * half_h \
            else m.height / 2
    return cx, cy, span


def pixel_m(fr: Frame, state: ViewState | None = None) -> float:
    """About one screen pixel in metres: at the default camera, or at the tab's camera
    (zoomed in presenter mode or in the inside-one-step view) given its state."""
    m = fr.scenario.map
    px = max(m.width, m.height) / render.SCREEN_PX
    return px if state is None else px * camera_view(fr, state)[2] / whole_span(fr)


def draw_tol(fr: Frame, state: ViewState) -> float:
    """How far (m) a drawn outline, ring or trail may stray from the true shape:
    `render.PX_TOL` screen pixels at the tab's camera (finer in the zoomed view)."""
    return render.PX_TOL * pixel_m(fr, state)


class Layer(Protocol):
    def update(self, frame: Frame) -> bool: ...

# Playback speeds offered in the panel (simulated seconds per wall second).
SPEEDS = {"0.25x": 0.25, "0.5x": 0.5, "1x (real time)": 1.0, "2x": 2.0, "5x": 5.0,
          "10x": 10.0, "max": math.inf}
