"""The map's layers: each draws one part of a `Frame` on a tab's viser scene.

A layer's `update(frame) -> bool` sends only what changed since its last call and says
whether it sent anything; the render loop calls every layer once per tick inside one
`client.atomic()` batch. `ViewState` is what the tab's user chose (tool, selection,
switches); layers read it, tools and the panel change it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from server.frame import Frame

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

    def changed(self) -> None:
        self.version += 1


class Layer(Protocol):
    def update(self, frame: Frame) -> bool: ...

# Playback speeds offered in the panel (simulated seconds per wall second).
SPEEDS = {"0.25x": 0.25, "0.5x": 0.5, "1x (real time)": 1.0, "2x": 2.0, "5x": 5.0,
          "10x": 10.0, "max": math.inf}
