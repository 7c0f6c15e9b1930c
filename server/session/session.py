"""One live session: a world (`WorldEditor`) and the runs on it (`RunSet`) under one lock,
read through one frozen `Frame`.

Intents go to the two parts: `session.world` edits the world (undoable; the edits are the
pure functions of `server.session.world_edit`), `session.runs` plays, pauses, steps and
changes planners. Edits apply between two planner steps. Every public method is
thread-safe; the view reads the live state only through `frame()`. `job_request()` is the
body of `POST /api/jobs` for the same world. No viser, no FastAPI here.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.contract.scenario import Scenario
from planner.planners.base import ParamError
from server.session import world_edit as we
from server.session.editor import WorldEditor
from server.session.frame import Frame
from server.session.live_run import candidates
from server.session.runset import RunSet


@dataclass(frozen=True)
class SessionLimits(we.WorldLimits):
    """What one session may cost (the world's limits plus the runs')."""

    max_runs: int = 4
    """Runs at once: the main planner plus compare planners."""
    max_upload_bytes: int = 4 * 1024 * 1024
    """Largest scenario file accepted from an upload."""
    max_speed: float = 200.0
    """Fastest pacing in simulated seconds per wall second ("max" is clamped to this)."""

    @classmethod
    def from_settings(cls, settings: Any) -> SessionLimits:
        """The REST API's limits (`server.settings.Settings`, AUV_*) for live worlds."""
        return cls(max_grid_nodes=settings.max_grid_cells,
                   max_obstacles=settings.max_obstacles,
                   max_upload_bytes=settings.max_request_bytes)


class Session:
    """One world + its runs under one lock; `frame()` is the one read of its state.

    `trusted`: the world's grid is not checked against the limits (a bundled world, the
    operator's `serve --scenario`, another session's world); its obstacles still are.
    `clock`: the wall clock playing is paced on (tests pass their own)."""

    def __init__(self, scenario: Scenario, limits: SessionLimits | None = None,
                 session_id: str | None = None, trusted: bool = False,
                 clock: Callable[[], float] = time.perf_counter):
        self.id = session_id or secrets.token_hex(4)
        self.limits = limits or SessionLimits()
        self._lock = threading.RLock()
        self.last_active = time.monotonic()
        self.world = WorldEditor(scenario, self.limits, self._lock, self.touch, trusted)
        self.runs = RunSet(self.world, self._lock, self.limits.max_runs,
                           self.limits.max_speed, self.id, self.touch, clock)

    def touch(self) -> None:
        self.last_active = time.monotonic()

    @property
    def closed(self) -> bool:
        return self.runs.closed

    def close(self) -> None:
        self.runs.close()

    def frame(self, field: bool = False, candidates: bool = False, wait: float | None = None,
              arrival: bool = True) -> Frame | None:
        """A frozen snapshot of all the view shows (`field`: the main run's fields, T_C only
        with `arrival`; `candidates`: its rollouts, paused); `wait`: None if a step holds it."""
        if not self._lock.acquire(timeout=-1 if wait is None else wait):
            return None
        try:
            return self._frame(field, candidates, arrival)
        finally:
            self._lock.release()

    def listing(self) -> dict[str, Any]:
        """What GET /live/sessions says of this session, read under its lock without a
        whole frame (a frame summarises every run's steps: a page polling thirty
        sessions cost the server as much as drawing them)."""
        with self._lock:
            rs, sc = self.runs, self.world.scenario
            return {"id": self.id, "scenario": sc.name, "planner": rs.planner,
                    "runs": [r.planner for r in rs.runs], "playing": rs.player.playing,
                    "t": rs.main.sim.t, "behind_s": rs.behind_s(),
                    "status": rs.main.status, "steps": rs.steps_taken,
                    "obstacles": len(sc.obstacles), "params": rs.params}

    def _frame(self, field: bool, with_candidates: bool, arrival: bool) -> Frame:
        rs, world = self.runs, self.world
        main, player = rs.main, rs.player
        p = getattr(main.sim.planner, "params", None)
        cands, cand_err = None, None
        if with_candidates and not player.playing:
            try:
                cands = candidates(main.sim)
            except ParamError as exc:
                cand_err = str(exc)
        return Frame(
            scenario=world.scenario, world_version=world.version,
            run_version=rs.version, steps=rs.steps_taken,
            playing=player.playing, smooth=player.smooth, speed=player.speed,
            since_step=time.perf_counter() - rs.last_step_wall,
            planner_dt=float(main.sim.planner_dt),
            horizon_s=float(getattr(p, "horizon", 20) * getattr(p, "dt", 0.1)),
            message=rs.message, can_undo=world.can_undo, planner=rs.planner,
            params=dict(vars(p)) if p is not None and hasattr(p, "__dict__") else {},
            runs=tuple(r.frame() for r in rs.runs), readouts=rs.readouts(),
            history=tuple(np.asarray(v, float) for v in main.hist),
            table=tuple(rs.metrics_table()),
            occ=main.sim.world.raster.occ, known_version=main.sim.sonar.known.version,
            field=main.sim.field_snapshot(arrival=arrival) if field else None,
            candidates=cands, candidates_error=cand_err,
            barrier_steps=tuple(rs.barrier_steps))

    def job_request(self) -> dict[str, Any]:
        """The body of `POST /api/jobs` that runs this world with this session's planners."""
        with self._lock:
            return {"scenario": self.world.scenario.model_dump(mode="json"),
                    "planners": self.runs.planners()}
