"""One live session: a world, a player and the runs on it, under one lock.

A `Session` holds the world (a `Scenario`; edits are the pure functions of
`server.session.world_edit`, with an undo `History`), a `Player` (pacing) and the runs (the main
planner's and one per compare planner), advanced together by one thread per session.
Edits apply between two planner steps. Every public method is thread-safe; the view reads
the live state only through `frame()`, one frozen `Frame`. `job_request()` is the body
of `POST /api/jobs` for the same world. No viser, no FastAPI here.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.contract.scenario import (
    Scenario,
    ScenarioError,
    dumps_scenario,
    loads_scenario,
)
from planner.planners.base import ParamError, available
from planner.sim.simulation import Simulation
from server.session import world_edit as we
from server.session.frame import Frame
from server.session.live_run import Run, candidates, readouts
from server.session.player import Player

MAX_SEEK_STEPS = 600  # planner steps one "next barrier break" search may take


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
    """One world + a player + its runs, advanced by a background thread while playing."""

    def __init__(self, scenario: Scenario, limits: SessionLimits | None = None,
                 session_id: str | None = None):
        self.id = session_id or secrets.token_hex(4)
        self.limits = limits or SessionLimits()
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        errs = we.cost_errors(scenario, self.limits)
        if errs:
            raise ScenarioError(errs)
        self.scenario = scenario
        self._history = we.History()
        self.planner = scenario.planner.name
        self.params: dict[str, Any] = dict(scenario.planner.params)
        self.compare: list[str] = []
        self.runs: list[Run] = []
        self.player = Player(self.limits.max_speed)
        self.world_version = 0
        self.run_version = 0
        self.steps_taken = 0
        self.message = ""
        self.barrier_steps: list[int] = []  # main-run steps seen breaking the barrier
        self.last_active = time.monotonic()
        self.closed = False
        self.last_step_wall = time.perf_counter()
        self._listeners: list[Callable[[str], None]] = []
        self._thread: threading.Thread | None = None
        self._table: tuple[Any, tuple[dict[str, Any], ...]] = (None, ())
        self._rebuild_runs()

    # -- bookkeeping ----------------------------------------------------------------------
    def touch(self) -> None:
        self.last_active = time.monotonic()

    @property
    def playing(self) -> bool:
        return self.player.playing

    def subscribe(self, fn: Callable[[str], None]) -> None:
        """`fn(event)` is called (from the run thread) on 'reached', 'collided', ... ."""
        self._listeners.append(fn)

    def _emit(self, event: str) -> None:
        for fn in list(self._listeners):
            try:
                fn(event)
            except Exception:  # a broken listener must not stop the run
                pass

    def close(self) -> None:
        with self._lock:
            self.closed = True
            self.player.pause()
            self._wake.notify_all()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)

    @property
    def main(self) -> Run:
        return self.runs[0]

    # -- runs -----------------------------------------------------------------------------
    def _new_run(self, planner: str, primary: bool) -> Run:
        """The main run takes the session's parameters; a compare planner its defaults,
        as `auv-sandbox run FILE --planner NAME` and a REST job of the saved file do."""
        return Run(planner, Simulation(self.scenario, planner, self.params if primary
                                       else {}))

    def _rebuild_runs(self) -> None:
        names = [self.planner] + [p for p in self.compare if p != self.planner]
        self.runs = [self._new_run(n, i == 0) for i, n in enumerate(names)]
        self.run_version += 1
        self.message = ""
        self.barrier_steps = []
        self.player.rewind()

    def reset(self) -> None:
        """Back to the start of the current world, paused."""
        with self._lock:
            self.touch()
            self.player.pause()
            self._rebuild_runs()

    @property
    def started(self) -> bool:
        return any(r.sim.k > 0 for r in self.runs)

    def set_planner(self, name: str) -> None:
        """Change the main planner from the next step on (the vehicle keeps its state)."""
        if name not in available():
            raise ParamError(f"planner.name: unknown planner '{name}'")
        with self._lock:
            self.touch()
            run = self.main
            params = dict(self.params)
            try:
                run.sim.set_params(params, planner=name)
            except ParamError:
                params = {}
                run.sim.set_params({}, planner=name)
            run.planner = name
            self.planner, self.params = name, params
            self.scenario = we.set_planner(self.scenario, name, params)

    def set_params(self, params: dict[str, Any]) -> None:
        """The main planner's parameters from the next step on (compare runs keep their
        defaults); ParamError leaves everything as it was."""
        with self._lock:
            self.touch()
            self.main.sim.set_params(params)  # raises before anything changes
            self.params = {**self.params, **params}
            self.scenario = we.set_planner(self.scenario, self.planner, self.params)

    def set_compare(self, planners: list[str]) -> None:
        """Further planners run on the same world; rebuilds every run (paused at t = 0)."""
        extra = [p for p in dict.fromkeys(planners) if p != self.planner]
        unknown = [p for p in extra if p not in available()]
        if unknown:
            raise ParamError(f"planner.name: unknown planner(s) {unknown}")
        if 1 + len(extra) > self.limits.max_runs:
            raise ParamError(f"compare: at most {self.limits.max_runs} runs at once")
        with self._lock:
            self.touch()
            self.compare = extra
            self.player.pause()
            self._rebuild_runs()

    # -- the world ------------------------------------------------------------------------
    def _apply_world(self, scenario: Scenario, undoable: bool = True,
                     restart: bool = False) -> None:
        errs = we.cost_errors(scenario, self.limits)
        if errs:
            raise ScenarioError(errs)
        with self._lock:
            self.touch()
            if undoable:
                self._history.push(self.scenario)
            self.scenario = scenario
            self.world_version += 1
            if restart or not self.started:
                if restart:
                    self.player.pause()
                self._rebuild_runs()
                return
            for i, run in enumerate(self.runs):
                if run.sim.k == 0:
                    self.runs[i] = self._new_run(run.planner, i == 0)
                elif not run.over:
                    run.sim.set_scenario(scenario)  # from the next step, fields recomputed
                    run.edited = True

    def edit(self, fn: Callable[..., Scenario | None], *args: Any, **kw: Any) -> bool:
        """Apply the pure edit `fn(world, ...)`; False when it changed nothing."""
        with self._lock:
            sc = fn(self.scenario, *args, **kw)  # ScenarioError names the field
            if sc is None:
                return False
            self._apply_world(sc)
            return True

    def undo(self) -> bool:
        """Undo the last edit of the world; False when there is nothing to undo."""
        with self._lock:
            prev = self._history.pop()
            if prev is None:
                return False
            self._apply_world(prev, undoable=False)
            return True

    @property
    def can_undo(self) -> bool:
        return bool(self._history)

    def load(self, scenario: Scenario) -> None:
        """Replace the world (undoable); the runs restart from its start, paused."""
        with self._lock:
            if scenario.planner.name in available():
                self.planner = scenario.planner.name
            self.params = dict(scenario.planner.params)
            self._apply_world(scenario, restart=True)

    def load_bundled(self, name: str) -> None:
        """Replace the world by a bundled scenario, by name only (never a path)."""
        from server.api.bundled import UnknownScenario, bundled

        try:
            scenario = bundled(name)
        except UnknownScenario as exc:
            raise ScenarioError([f"scenario: {exc}"]) from None
        self.load(scenario)

    def load_text(self, text: str | bytes) -> Scenario:
        """Load an uploaded file; raises ScenarioError (world kept) when it is invalid."""
        if len(text) > self.limits.max_upload_bytes:
            raise ScenarioError([f"(file): larger than {self.limits.max_upload_bytes} bytes"])
        if isinstance(text, bytes):
            try:
                text = text.decode("utf-8")
            except UnicodeDecodeError:
                raise ScenarioError(["(file): not UTF-8 text"]) from None
        sc = loads_scenario(text)
        self.load(sc)
        return sc

    def import_coast(self, bbox: str, size: float,
                     progress: Callable[[str], None] | None = None) -> Scenario:
        """Load the real coast in `bbox` as a `size` m square world (world_edit.coast)."""
        sc = we.coast(bbox, size, progress)
        self.load(sc)
        return sc

    def new_world(self, width: float = 100.0, height: float = 100.0,
                  resolution: float = 0.5) -> None:
        self.load(we.blank(width, height, resolution))

    def dumps(self) -> str:
        """The current world in the file contract's format."""
        with self._lock:
            return dumps_scenario(self.scenario)

    def add_obstacle(self, obstacle: dict[str, Any]) -> int:
        """Append an obstacle (contract form); returns its index."""
        with self._lock:
            n = len(self.scenario.obstacles)
            if n + 1 > self.limits.max_obstacles:
                raise ScenarioError([f"obstacles: more than {self.limits.max_obstacles}"])
            self.edit(we.add_obstacle, obstacle)
            return n

    def remove_obstacle(self, index: int) -> None:
        self.edit(we.remove_obstacle, index)

    def move_obstacle(self, index: int, dx: float, dy: float) -> None:
        self.edit(we.move_obstacle, index, dx, dy)

    def set_velocity(self, index: int, vx: float, vy: float) -> None:
        self.edit(we.set_velocity, index, vx, vy)

    def set_start(self, x: float, y: float, heading: float | None = None) -> None:
        self.edit(we.set_start, x, y, heading)

    def set_goal(self, x: float, y: float, tolerance: float | None = None) -> None:
        self.edit(we.set_goal, x, y, tolerance)

    def set_sensing(self, mode: str | None = None, sonar_range: float | None = None) -> None:
        self.edit(we.set_sensing, mode, sonar_range)

    def paint(self, points: list[tuple[float, float]], radius: float,
              erase: bool = False) -> bool:
        """Brush (or erase) raster cells near a stroke; one stroke is one undoable edit."""
        return self.edit(we.paint, points, radius, erase)

    def describe_obstacle(self, index: int) -> str:
        with self._lock:
            return we.describe(self.scenario, index)

    # -- running --------------------------------------------------------------------------
    def play(self) -> None:
        with self._lock:
            self.touch()
            if all(r.over for r in self.runs):
                return
            self.player.play()
            self._ensure_thread()
            self._wake.notify_all()

    def pause(self) -> None:
        with self._lock:
            self.touch()
            self.player.pause()

    def set_speed(self, speed: float) -> None:
        """Simulated seconds per wall second (math.inf: as fast as it goes)."""
        with self._lock:
            self.touch()
            self.player.set_speed(speed)

    def step_once(self) -> None:
        """One planner step of every run (pauses the run)."""
        with self._lock:
            self.touch()
            self.player.pause()
            self._step_all()

    def seek_barrier_break(self, max_steps: int = MAX_SEEK_STEPS) -> int | None:
        """Step (paused) until the main run's candidates at the current state include
        some that break the barrier; returns how many break it, None if the run ended or
        `max_steps` steps passed without one. Planners without candidates: ParamError."""
        with self._lock:
            self.touch()
            self.player.pause()
            for _ in range(max_steps + 1):
                c = self._candidates()
                bad = int((~c["cbf_ok"]).sum())
                if bad:
                    k = self.main.sim.k
                    if k not in self.barrier_steps:
                        self.barrier_steps.append(k)
                    return bad
                if self.main.over or not self._step_all():
                    return None
            return None

    def _step_all(self) -> bool:
        """One planner step of every run still going; False when all have ended."""
        any_ran = False
        for i, run in enumerate(self.runs):
            if run.over:
                continue
            try:
                rec = run.sim.step()
            except Exception as exc:  # shown to the user; the session stays usable
                run.error = f"{type(exc).__name__}: {exc}"
                if i == 0:
                    self._finish(run)
                continue
            any_ran = True
            self.steps_taken += 1
            self.last_step_wall = time.perf_counter()
            run.record(rec)
            if i == 0 and run.sim.done:
                self._finish(run)
        if not any_ran:
            self.player.pause()
        return any_ran

    def _finish(self, run: Run) -> None:
        sim, st = run.sim, run.status
        if st == "reached":
            self.message = (f"Goal reached at t = {sim.t:.1f} s "
                            f"(min clearance {sim.min_clearance:.2f} m).")
        elif st == "collided":
            self.message = f"Collision at t = {sim.t:.1f} s: the vehicle touched an obstacle."
        elif st == "timeout":
            self.message = (f"Time limit {self.scenario.simulation.max_time:.0f} s reached "
                            "without arriving.")
        else:
            self.message = f"The planner failed: {run.error}"
        self._emit(st)

    def _ensure_thread(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._loop, name=f"session-{self.id}",
                                            daemon=True)
            self._thread.start()

    def _loop(self) -> None:
        while True:
            with self._lock:
                while not self.closed and not self.player.playing:
                    self._wake.wait(timeout=1.0)
                if self.closed:
                    return
                # pace on the runs still going: a finished main run must not let the
                # compare runs race ahead of the chosen speed
                going = [r.sim.t for r in self.runs if not r.over]
                wait = self.player.wait_s(max(going) if going else self.main.sim.t,
                                          time.perf_counter())
                newly_infeasible = False
                if wait <= 0:
                    before = self.main.infeasible_steps
                    self._step_all()
                    newly_infeasible = self.main.infeasible_steps > before
            if newly_infeasible:
                self._emit("infeasible")
            # release the lock (and the GIL) between steps so the view and the REST API
            # are never starved, even at "max" speed
            time.sleep(min(wait, 0.05) if wait > 0 else 0.0005)

    # -- what the view reads ----------------------------------------------------------------
    def _readouts(self) -> dict[str, Any]:
        return readouts(self.main, self.scenario.goal)

    def readouts(self) -> dict[str, Any]:
        """Live numbers of the main run."""
        with self._lock:
            return self._readouts()

    def metrics_table(self) -> list[dict[str, Any]]:
        """One row of metrics per run (the compare table)."""
        with self._lock:
            key = (self.steps_taken, self.run_version, self.world_version)
            if self._table[0] != key:
                self._table = (key, tuple(run.table_row() for run in self.runs))
            return [dict(r) for r in self._table[1]]

    def frame(self, field: bool = False, candidates: bool = False, wait: float | None = None,
              arrival: bool = True) -> Frame | None:
        """A frozen snapshot of all the view shows (`field`: the main run's fields, T_C only
        with `arrival`; `candidates`: its rollouts, paused); `wait`: None if a step holds it."""
        if not self._lock.acquire(timeout=-1 if wait is None else wait):
            return None
        try:
            main = self.main
            p = getattr(main.sim.planner, "params", None)
            cands, cand_err = None, None
            if candidates and not self.player.playing:
                try:
                    cands = self._candidates()
                except ParamError as exc:
                    cand_err = str(exc)
            return Frame(
                scenario=self.scenario, world_version=self.world_version,
                run_version=self.run_version, steps=self.steps_taken,
                playing=self.player.playing, smooth=self.player.smooth, speed=self.player.speed,
                since_step=time.perf_counter() - self.last_step_wall,
                planner_dt=float(main.sim.planner_dt),
                horizon_s=float(getattr(p, "horizon", 20) * getattr(p, "dt", 0.1)),
                message=self.message, can_undo=bool(self._history), planner=self.planner,
                params=dict(vars(p)) if p is not None and hasattr(p, "__dict__") else {},
                runs=tuple(r.frame() for r in self.runs), readouts=self._readouts(),
                history=tuple(np.asarray(v, float) for v in main.hist),
                table=tuple(self.metrics_table()),
                occ=main.sim.world.raster.occ, known_version=main.sim.sonar.known.version,
                field=main.sim.field_snapshot(arrival=arrival) if field else None,
                candidates=cands, candidates_error=cand_err,
                barrier_steps=tuple(self.barrier_steps))
        finally:
            self._lock.release()

    def job_request(self) -> dict[str, Any]:
        """The body of `POST /api/jobs` that runs this world with this session's planners."""
        with self._lock:
            planners = list(dict.fromkeys(r.planner for r in self.runs))
            return {"scenario": self.scenario.model_dump(mode="json"), "planners": planners}

    def field(self, index: int = 0):
        """The run's arrival-time and barrier fields now (moving obstacles included)."""
        with self._lock:
            return self.runs[index].sim.field_snapshot()

    def _candidates(self) -> dict[str, Any]:
        return candidates(self.main.sim)

    def peek_candidates(self, index: int = 0) -> dict[str, Any]:
        """Every candidate rollout the main planner would weigh here, with whether it meets
        the barrier (CBF) and no-reversing constraints (not advanced; ParamError if none)."""
        if index != 0:
            raise ParamError("candidates: only the main run's are shown")
        with self._lock:
            return self._candidates()
