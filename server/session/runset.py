"""The runs of one live session: the main planner's and the compare planners', on the
session's world, paced by a `Player` and advanced together by one thread while playing.

A `RunSet` reads the world from the session's `WorldEditor` and rebuilds or updates its
runs when the editor says the world changed (`world_changed`): between two planner steps,
under the session's lock. It says what happened to its listeners ('reached', 'collided',
'timeout', 'error', 'infeasible'). No web.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from planner.contract.scenario import Scenario
from planner.planners.base import ParamError, available
from planner.sim.simulation3d import make_simulation
from server.session.editor import WorldEditor
from server.session.live_run import Run, candidates, readouts
from server.session.player import Player

MAX_SEEK_STEPS = 600  # planner steps one "next barrier break" search may take
CATCH_UP_S = 0.02  # a late real-time run holds the lock this long at most to catch up


class RunSet:
    """The main run plus compare runs on the editor's world, and the thread that plays
    them."""

    def __init__(self, world: WorldEditor, lock: threading.RLock, max_runs: int = 4,
                 max_speed: float = 200.0, name: str = "",
                 touch: Callable[[], None] = lambda: None,
                 clock: Callable[[], float] = time.perf_counter):
        self.world = world
        self.clock = clock  # the wall clock the player paces on (seconds)
        self.max_runs = max_runs
        self._lock = lock
        self._wake = threading.Condition(lock)
        self._touch = touch
        self._name = name
        sc = world.scenario
        self.planner = sc.planner.name
        self.params: dict[str, Any] = dict(sc.planner.params)
        self.compare: list[str] = []
        self.runs: list[Run] = []
        self.player = Player(max_speed)
        self.version = 0
        self.steps_taken = 0
        self.message = ""
        self.barrier_steps: list[int] = []  # main-run steps seen breaking the barrier
        self.closed = False
        self.last_step_wall = time.perf_counter()
        self._listeners: list[Callable[[str], None]] = []
        self._end_listeners: list[Callable[[int, Run], None]] = []
        self._thread: threading.Thread | None = None
        self.parked = threading.Event()  # set while the run thread waits for Play
        # `admit(runs) -> reason | None`: the server's memory budget (SessionManager)
        self.admit: Callable[[int], str | None] | None = None
        self.lag_s = 0.0  # how late the steps come at a real-time-ish speed (smoothed), s
        self._table: tuple[Any, tuple[dict[str, Any], ...]] = (None, ())
        world.listener = self.world_changed
        self._rebuild()

    # -- bookkeeping ----------------------------------------------------------------------
    @property
    def main(self) -> Run:
        return self.runs[0]

    @property
    def playing(self) -> bool:
        return self.player.playing

    @property
    def started(self) -> bool:
        return any(r.sim.k > 0 for r in self.runs)

    def subscribe(self, fn: Callable[[str], None]) -> None:
        """`fn(event)` is called (from the run thread) on 'reached', 'collided', ... ."""
        self._listeners.append(fn)

    def unsubscribe(self, fn: Callable[[str], None]) -> None:
        if fn in self._listeners:
            self._listeners.remove(fn)

    def on_run_end(self, fn: Callable[[int, Run], None]) -> None:
        """`fn(index, run)` once when a run (main: 0, or a compare run) ends: reached,
        collided, timed out or failed (from the run thread, under the session's lock)."""
        self._end_listeners.append(fn)

    def _ended(self, index: int, run: Run) -> None:
        for fn in list(self._end_listeners):
            try:
                fn(index, run)
            except Exception:  # a broken listener must not stop the run
                pass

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

    # -- building runs --------------------------------------------------------------------
    def _new_run(self, planner: str, primary: bool) -> Run:
        """The main run takes the session's parameters; a compare planner its defaults,
        as `auv-sandbox run FILE --planner NAME` and a REST job of the saved file do."""
        return Run(planner, make_simulation(self.world.scenario, planner,
                                            self.params if primary else {}))

    def _rebuild(self) -> None:
        names = [self.planner] + [p for p in self.compare if p != self.planner]
        self.runs = [self._new_run(n, i == 0) for i, n in enumerate(names)]
        self.version += 1
        self.message = ""
        self.barrier_steps = []
        self.player.rewind()

    def world_changed(self, scenario: Scenario, loaded: bool) -> None:
        """The editor's listener (called under the lock): a loaded world restarts every
        run, paused, with its planner; an edit restarts the runs not started yet and
        reaches the others from their next step (fields recomputed), marked as edited; in a
        3D world an edit restarts every run, paused."""
        if loaded:
            if scenario.planner.name in available():
                self.planner = scenario.planner.name
            self.params = dict(scenario.planner.params)
            self.player.pause()
            self._rebuild()
            return
        if not self.started:
            self._rebuild()
            return
        if scenario.is_3d:  # a 3D run takes no live edit (Simulation3D.set_scenario):
            self.player.pause()  # the edited world starts over, paused
            self._rebuild()
            return
        for i, run in enumerate(self.runs):
            if run.sim.k == 0:
                self.runs[i] = self._new_run(run.planner, i == 0)
            elif not run.over:
                run.sim.set_scenario(scenario)
                run.edited = True

    def reset(self) -> None:
        """Back to the start of the current world, paused."""
        with self._lock:
            self._touch()
            self.player.pause()
            self._rebuild()

    # -- planners -------------------------------------------------------------------------
    def set_planner(self, name: str) -> None:
        """Change the main planner from the next step on (the vehicle keeps its state)."""
        if name not in available():
            raise ParamError(f"planner.name: unknown planner '{name}'")
        with self._lock:
            self._touch()
            run = self.main
            params = dict(self.params)
            try:
                run.sim.set_params(params, planner=name)
            except ParamError:
                params = {}
                run.sim.set_params({}, planner=name)
            run.planner = name
            self.planner, self.params = name, params
            self.world.set_planner_entry(name, params)

    def set_params(self, params: dict[str, Any]) -> None:
        """The main planner's parameters from the next step on (compare runs keep their
        defaults); ParamError leaves everything as it was."""
        with self._lock:
            self._touch()
            self.main.sim.set_params(params)  # raises before anything changes
            self.params = {**self.params, **params}
            self.world.set_planner_entry(self.planner, self.params)

    def set_compare(self, planners: list[str]) -> None:
        """Further planners run on the same world; rebuilds every run (paused at t = 0)."""
        extra = [p for p in dict.fromkeys(planners) if p != self.planner]
        unknown = [p for p in extra if p not in available()]
        if unknown:
            raise ParamError(f"planner.name: unknown planner(s) {unknown}")
        if 1 + len(extra) > self.max_runs:
            raise ParamError(f"compare: at most {self.max_runs} runs at once")
        why = self.admit(1 + len(extra)) if self.admit is not None else None
        if why:
            raise ParamError(f"compare: {why}")
        with self._lock:
            self._touch()
            self.compare = extra
            self.player.pause()
            self._rebuild()

    # -- playing --------------------------------------------------------------------------
    def play(self) -> None:
        with self._lock:
            self._touch()
            if all(r.over for r in self.runs):
                return
            self.player.play()
            self._pace()  # anchored now: the simulated clock follows from this instant
            self._ensure_thread()
            self._wake.notify_all()

    def pause(self) -> None:
        with self._lock:
            self._touch()
            self.player.pause()

    def set_speed(self, speed: float) -> None:
        """Simulated seconds per wall second (math.inf: as fast as it goes)."""
        with self._lock:
            self._touch()
            self.player.set_speed(speed)
            if self.player.playing:
                self._pace()

    def step_once(self) -> None:
        """One planner step of every run (pauses the run)."""
        with self._lock:
            self._touch()
            self.player.pause()
            self._step_all()

    def seek_barrier_break(self, max_steps: int = MAX_SEEK_STEPS) -> int | None:
        """Step (paused) until the main run's candidates at the current state include
        some that break the barrier; returns how many break it, None if the run ended or
        `max_steps` steps passed without one. Planners without candidates: ParamError."""
        with self._lock:
            self._touch()
            self.player.pause()
            for _ in range(max_steps + 1):
                c = candidates(self.main.sim)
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
                self._ended(i, run)
                continue
            any_ran = True
            self.steps_taken += 1
            self.last_step_wall = time.perf_counter()
            run.record(rec)
            if run.sim.done:
                if i == 0:
                    self._finish(run)
                self._ended(i, run)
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
            self.message = (f"Time limit {self.world.scenario.simulation.max_time:.0f} s "
                            "reached without arriving.")
        else:
            self.message = f"The planner failed: {run.error}"
        self._emit(st)

    def _ensure_thread(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._loop, name=f"runs-{self._name}",
                                            daemon=True)
            self._thread.start()

    def _paced_t(self) -> float:
        """The simulated time the pace follows: that of the runs still going (a finished
        main run must not let the compare runs race ahead of the chosen speed)."""
        going = [r.sim.t for r in self.runs if not r.over]
        return max(going) if going else self.main.sim.t

    def _pace(self) -> float:
        """Wall seconds until the next step is due (the player anchors at its first call
        after Play or a change of speed)."""
        return self.player.wait_s(self._paced_t(), self.clock())

    def behind_s(self) -> float | None:
        """How many wall seconds the next step is overdue (0: the simulation keeps its
        speed; None: not playing at a real-time-ish speed). Player.behind_s."""
        with self._lock:
            return self.player.behind_s(self._paced_t(), self.clock())

    def _catch_up(self) -> None:
        """A late run at a real-time-ish speed takes the steps already due in one go
        (for at most CATCH_UP_S): one step a turn, a run thread waits for the interpreter
        between steps behind thirty sessions' render threads and never makes up a late
        start. Caller holds the lock."""
        if not self.player.smooth:
            return
        end = time.perf_counter() + CATCH_UP_S
        while (self.player.playing and time.perf_counter() < end and self._pace() <= 0
               and self._step_all()):
            pass

    def _loop(self) -> None:
        while True:
            with self._lock:
                while not self.closed and not self.player.playing:
                    self.parked.set()
                    self._wake.wait(timeout=1.0)
                self.parked.clear()
                if self.closed:
                    return
                wait = self._pace()
                if self.player.smooth:
                    self.lag_s = 0.8 * self.lag_s + 0.2 * max(0.0, -wait)
                else:
                    self.lag_s = 0.0
                newly_infeasible = False
                if wait <= 0:
                    before = self.main.infeasible_steps
                    self._step_all()
                    self._catch_up()
                    newly_infeasible = self.main.infeasible_steps > before
            if newly_infeasible:
                self._emit("infeasible")
            # release the lock (and the GIL) between steps so the view and the REST API
            # are never starved, even at "max" speed
            time.sleep(min(wait, 0.05) if wait > 0 else 0.0005)

    # -- what the view reads ----------------------------------------------------------------
    def readouts(self) -> dict[str, Any]:
        """Live numbers of the main run."""
        with self._lock:
            return readouts(self.main, self.world.scenario.goal)

    def metrics_table(self) -> list[dict[str, Any]]:
        """One row of metrics per run (the compare table)."""
        with self._lock:
            key = (self.steps_taken, self.version, self.world.version)
            if self._table[0] != key:
                self._table = (key, tuple(run.table_row() for run in self.runs))
            return [dict(r) for r in self._table[1]]

    def field(self, index: int = 0):
        """The run's arrival-time and barrier fields now (moving obstacles included)."""
        with self._lock:
            return self.runs[index].sim.field_snapshot()

    def peek_candidates(self, index: int = 0) -> dict[str, Any]:
        """Every candidate rollout the main planner would weigh here, with whether it meets
        the barrier (CBF) and no-reversing constraints (not advanced; ParamError if none)."""
        if index != 0:
            raise ParamError("candidates: only the main run's are shown")
        with self._lock:
            return candidates(self.main.sim)

    def planners(self) -> list[str]:
        """The distinct planners of the runs, main first."""
        with self._lock:
            return list(dict.fromkeys(r.planner for r in self.runs))
