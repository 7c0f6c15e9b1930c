"""The map's layers: each draws one part of a `Frame` on a tab's viser scene.

A layer's `update(frame) -> bool` sends only what changed since its last call and says
whether it sent anything; the render loop calls every layer once per tick inside one
`client.atomic()` batch. `ViewState` is what the tab's user chose (tool, selection,
switches); layers read it, tools and the panel change it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from server.live import render
from server.session.frame import Frame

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
    version: int = 0  # bumped on every change, so layers redraw what depends on it
    # called on every change (the tab's render loop draws it at once, not a tick later)
    listener: Callable[[], None] | None = dataclasses.field(default=None, repr=False,
                                                            compare=False)

    def changed(self) -> None:
        self.version += 1
        if self.listener is not None:
            self.listener()


def camera_view(fr: Frame, state: ViewState) -> tuple[float, float, float]:
    """Where the tab's camera looks (x, y) and the height (m) of map it shows: the whole
    map, or in the inside-one-step view the vehicle's reach over the horizon."""
    m = fr.scenario.map
    if state.show_candidates:
        p = fr.params
        reach = p.get("horizon", 20) * p.get("dt", 0.1) * p.get("u_max", 2.0)
        return fr.main.x, fr.main.y, max(3.0 * reach, 8.0)
    return m.width / 2, m.height / 2, max(m.height, m.width / 1.25) * 1.06


def draw_tol(fr: Frame, state: ViewState) -> float:
    """How far (m) a drawn outline, ring or trail may stray from the true shape:
    `render.PX_TOL` screen pixels at the tab's camera (finer in the zoomed view)."""
    m = fr.scenario.map
    whole = max(m.height, m.width / 1.25) * 1.06
    px = max(m.width, m.height) / render.SCREEN_PX
    return render.PX_TOL * px * camera_view(fr, state)[2] / whole


class Layer(Protocol):
    def update(self, frame: Frame) -> bool: ...

# Playback speeds offered in the panel (simulated seconds per wall second).
SPEEDS = {"0.25x": 0.25, "0.5x": 0.5, "1x (real time)": 1.0, "2x": 2.0, "5x": 5.0,
          "10x": 10.0, "max": math.inf}
