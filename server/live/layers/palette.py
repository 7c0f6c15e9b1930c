"""The map's colours and line widths: the standard palette, and presenter mode's high
contrast one (for a projector: darker shapes, saturated runs, a black sonar ring on the
pale water, every line twice as wide)."""

from __future__ import annotations

from dataclasses import dataclass

from server.live import render
from server.live.layers import ViewState

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class Palette:
    name: str
    static: RGB  # a static obstacle's fill
    moving: RGB  # a moving obstacle's fill
    fill_opacity: float
    outline: RGB  # obstacles' outlines
    mover_arrow: RGB
    ghosts: RGB  # a mover's outlines over the horizon
    selected: RGB
    border: RGB  # the map's edge
    start: RGB
    start_line: RGB
    knob: RGB
    goal: RGB
    goal_ring: RGB
    runs: tuple[RGB, ...]  # run 1 (the main planner), 2, 3, 4
    plan: RGB  # the main run's predicted horizon
    sonar: RGB
    hit: RGB  # the cross where a run collided
    line_scale: float  # every line's width, times this

    def run(self, j: int) -> RGB:
        return self.runs[j % len(self.runs)]


STANDARD = Palette(
    "standard", static=(90, 96, 110), moving=(70, 110, 200), fill_opacity=0.55,
    outline=(30, 30, 40), mover_arrow=(20, 60, 220), ghosts=(70, 110, 200),
    selected=(255, 214, 0), border=(40, 40, 40), start=(30, 170, 60),
    start_line=(30, 140, 50), knob=(20, 110, 40), goal=(220, 40, 40),
    goal_ring=(160, 20, 20),
    runs=tuple(render.RUN_COLOURS), plan=(255, 0, 255), sonar=(255, 255, 255),
    hit=(255, 0, 0), line_scale=1.0)

HIGH_CONTRAST = Palette(
    "high contrast", static=(20, 20, 28), moving=(0, 60, 210), fill_opacity=0.9,
    outline=(0, 0, 0), mover_arrow=(0, 40, 255), ghosts=(0, 60, 210),
    selected=(255, 200, 0), border=(0, 0, 0), start=(0, 170, 40), start_line=(0, 120, 30),
    knob=(0, 90, 20), goal=(235, 0, 0), goal_ring=(150, 0, 0),
    runs=((235, 0, 0), (0, 90, 255), (255, 140, 0), (160, 0, 220)),
    plan=(255, 0, 255), sonar=(0, 0, 0), hit=(255, 0, 0), line_scale=2.0)


def palette(state: ViewState) -> Palette:
    return HIGH_CONTRAST if state.presenter else STANDARD


def look(state: ViewState) -> tuple:
    """What a layer's drawing depends on of presenter mode (redraw when it changes)."""
    return (state.presenter, state.label_scale)
