"""The frozen snapshot of a session that one rendered frame of the live view reads.

`Session.frame()` builds it under the session's lock; the view reads nothing else of the
live state. Arrays in it are copies: the run thread never changes them afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.scenario import Scenario
from planner.sim import FieldSnapshot


@dataclass(frozen=True)
class RunFrame:
    """One run's state at the frame."""

    planner: str
    x: float
    y: float
    heading: float
    u: float
    t: float
    k: int
    status: str  # running | reached | collided | timeout | error
    predicted: np.ndarray | None  # (p + 1, 2) the last plan, None before the first step
    trail: np.ndarray  # (n, 2) the path so far (one point per planner step)
    edited: bool  # the world was edited while this run was going
    error: str | None = None


@dataclass(frozen=True)
class Frame:
    """Everything the view draws, at one instant."""

    scenario: Scenario
    world_version: int  # bumped on every change of the world
    run_version: int  # bumped when the runs are rebuilt (reset, load, compare)
    steps: int  # planner steps taken over all runs
    playing: bool
    smooth: bool  # poses may be extrapolated between planner steps
    speed: float
    since_step: float  # wall seconds since the last planner step
    planner_dt: float
    horizon_s: float  # the main planner's horizon, s (ghosts of moving obstacles)
    message: str  # the plain-words outcome of the main run
    can_undo: bool
    planner: str
    params: dict[str, Any]  # the main planner's parameters in effect
    runs: tuple[RunFrame, ...]
    readouts: dict[str, Any]
    history: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # t, speed, h, clearance
    table: tuple[dict[str, Any], ...]  # one metrics row per run
    occ: np.ndarray  # (ny, nx) true obstacle cells of the main run's world now
    known_version: int
    field: FieldSnapshot | None = None  # with frame(field=True)
    candidates: dict[str, Any] | None = None  # with frame(candidates=True), when paused
    candidates_error: str | None = None
    barrier_steps: tuple[int, ...] = ()
    """Steps of the main run (k) whose candidates were seen breaking the barrier."""

    @property
    def main(self) -> RunFrame:
        return self.runs[0]
