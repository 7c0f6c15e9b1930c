"""The frozen snapshot of a session that one rendered frame of the live view reads.

`Session.frame()` builds it under the session's lock; the view reads nothing else of the
live state. Arrays in it are copies: the run thread never changes them afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.contract.scenario import Scenario
from planner.sim.simulation import FieldSnapshot


@dataclass(frozen=True)
class TrackFrame:
    """One tracked mover (`sensing.track_movers`): the estimate beside the truth."""

    source: int  # obstacles[source], the obstacle the track follows
    x: float  # estimated reference point (a circle's centre, a polygon's centroid), m
    y: float
    vx: float  # estimated velocity, m/s
    vy: float
    cov: np.ndarray  # (2, 2) covariance of the estimated position, m^2
    true_x: float  # the obstacle's true reference point and velocity at the same time
    true_y: float
    true_vx: float
    true_vy: float
    horizon_s: float = 0.0  # the planner's horizon, s
    cov_horizon: np.ndarray | None = None  # (2, 2) at the horizon's end, at x + v horizon_s


@dataclass(frozen=True)
class SensingFrame:
    """What a run's noisy sonar and mover tracker hold (`sensing.noise`, `track_movers`)."""

    scan: int  # bumped at every noisy scan; `echoes` and `evidence` are that scan's
    echoes: np.ndarray  # (n, 2) world points of the last scan's echoes, false ones included
    evidence: np.ndarray | None  # (ny, nx) log-odds of the evidence map (node grid), or None
    threshold: float  # log-odds above which a node counts as a known obstacle
    tracks: tuple[TrackFrame, ...] = ()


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
    sensing: SensingFrame | None = None  # with sensing.noise (local) or track_movers
    # a 3D world's (None in 2D): the height now, the trail's and the plan's heights (m)
    z: float | None = None
    trail_z: np.ndarray | None = None  # (n,) beside `trail`
    predicted_z: np.ndarray | None = None  # (p + 1,) beside `predicted`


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
    field: FieldSnapshot | Any | None = None  # with frame(field=True); 3D: FieldSnapshot3D
    candidates: dict[str, Any] | None = None  # with frame(candidates=True), when paused
    candidates_error: str | None = None
    barrier_steps: tuple[int, ...] = ()
    """Steps of the main run (k) whose candidates were seen breaking the barrier."""

    @property
    def main(self) -> RunFrame:
        return self.runs[0]

    @property
    def current_arrows(self) -> np.ndarray | None:
        """The world's current on a coarse lattice, None in still water."""
        return current_lattice(self.scenario)


def current_lattice(sc: Scenario, n: int = 12) -> np.ndarray | None:
    """(m, 4) rows x, y, vx, vy (m, m/s): `environment.current` sampled at the centres of
    an n x n lattice over the map (fewer along a short side); None in still water."""
    from planner.world.currents import make_current

    cur = make_current(sc.environment.current)
    if cur is None:
        return None
    W, H = sc.map.width, sc.map.height
    step = max(W, H) / n
    xs = np.arange(step / 2, W, step)
    ys = np.arange(step / 2, H, step)
    X, Y = np.meshgrid(xs, ys)
    vx, vy = cur.velocity(X.ravel(), Y.ravel())
    return np.column_stack([X.ravel(), Y.ravel(), np.ravel(vx), np.ravel(vy)])
