"""One world and its runs: the object both the live view and the REST side drive.

A `Session` holds the world being edited (a validated `Scenario`, with an undo stack) and
the runs on it: the main planner's run and, in compare mode, one run per further planner,
all advanced together by one background thread per session, paced by a speed factor
(simulated seconds per wall second; `math.inf` runs as fast as it goes). Edits and
parameter changes are applied between two planner steps, so they take effect at the next
step. Every public method is thread-safe (one lock per session).

`SessionManager` owns the sessions: it bounds how many exist, closes idle ones, and caps
the cost of a world (grid size, compare runs). Nothing here imports viser or FastAPI.
"""

from __future__ import annotations

import math
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.planners.base import Observation, ParamError, available
from planner.scenario import (
    Scenario,
    ScenarioError,
    dumps_scenario,
    load_scenario,
    loads_scenario,
    parse_scenario,
)
from planner.sim import FieldSnapshot, Simulation, StepRecord

MAX_UNDO = 50
MAX_HISTORY = 4000  # points kept per run for the live plot; older ones are thinned


@dataclass(frozen=True)
class SessionLimits:
    """What one session may cost."""

    max_grid_nodes: int = 250_000
    """Field grid nodes of a world (a 500 x 500 grid recomputes its fields in ~0.1 s)."""
    max_obstacles: int = 500
    """Obstacles in a world drawn or uploaded in the browser."""
    max_runs: int = 4
    """Runs at once: the main planner plus compare planners."""
    max_upload_bytes: int = 4 * 1024 * 1024
    """Largest scenario file accepted from an upload."""
    max_speed: float = 200.0
    """Fastest pacing in simulated seconds per wall second ("max" is clamped to this)."""


@dataclass
class Run:
    """One planner's run on the session's world, with what the live plot needs."""

    planner: str
    sim: Simulation
    last: StepRecord | None = None
    hist_t: list[float] = field(default_factory=list)
    hist_speed: list[float] = field(default_factory=list)
    hist_h: list[float] = field(default_factory=list)
    hist_clearance: list[float] = field(default_factory=list)
    infeasible_steps: int = 0
    error: str | None = None  # an exception raised by the planner stops this run

    @property
    def status(self) -> str:
        return "error" if self.error else self.sim.status

    def record(self, rec: StepRecord) -> None:
        self.last = rec
        if rec.decision.fallback is not None:
            self.infeasible_steps += 1
        h = rec.decision.h
        self.hist_t.append(rec.t)
        self.hist_speed.append(rec.u)
        self.hist_h.append(float(h) if math.isfinite(h) else float("nan"))
        self.hist_clearance.append(float(rec.clearance))
        if len(self.hist_t) > MAX_HISTORY:
            for lst in (self.hist_t, self.hist_speed, self.hist_h, self.hist_clearance):
                del lst[1::2]


def scenario_cost_errors(sc: Scenario, limits: SessionLimits) -> list[str]:
    """Reasons a world is too costly for a live session (empty when it is fine)."""
    ny, nx = sc.map.shape
    errs = []
    if ny * nx > limits.max_grid_nodes:
        errs.append(
            f"map: a {nx} x {ny} grid has more than {limits.max_grid_nodes} nodes; "
            "use a coarser map.resolution for the live view"
        )
    if len(sc.obstacles) > limits.max_obstacles:
        errs.append(f"obstacles: more than {limits.max_obstacles} obstacles")
    return errs


def blank_scenario(width: float = 100.0, height: float = 100.0,
                   resolution: float = 0.5) -> Scenario:
    """An empty world: start near the lower-left corner, goal near the upper-right."""
    return parse_scenario({
        "format": 1, "name": "new-world", "description": "",
        "map": {"width": width, "height": height, "resolution": resolution},
        "start": {"x": 0.05 * width, "y": 0.05 * height, "heading": math.atan2(height, width)},
        "goal": {"x": 0.9 * width, "y": 0.9 * height, "tolerance": 1.0},
        "obstacles": [],
    })


class Session:
    """One world + its runs, advanced by a background thread while playing."""

    def __init__(self, scenario: Scenario, limits: SessionLimits | None = None,
                 session_id: str | None = None):
        self.id = session_id or secrets.token_hex(4)
        self.limits = limits or SessionLimits()
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        errs = scenario_cost_errors(scenario, self.limits)
        if errs:
            raise ScenarioError(errs)
        self.scenario = scenario
        self._undo: list[Scenario] = []
        self.planner = scenario.planner.name
        self.params: dict[str, Any] = dict(scenario.planner.params)
        self.compare: list[str] = []
        self.runs: list[Run] = []
        self.playing = False
        self.speed = 1.0
        self.world_version = 0  # bumped on every change of the world (redraw obstacles)
        self.run_version = 0  # bumped when the runs are rebuilt (reset, load, compare)
        self.steps_taken = 0  # total planner steps over all runs (the view polls it)
        self.message = ""  # the plain-words outcome of the main run ("Goal reached ...")
        self.created = time.monotonic()
        self.last_active = time.monotonic()
        self.closed = False
        self._pace: tuple[float, float] | None = None  # (wall, sim t) anchor while playing
        self.last_step_wall = time.perf_counter()  # when the last planner step ended
        self._listeners: list[Callable[[str], None]] = []
        self._thread: threading.Thread | None = None
        self._rebuild_runs()

    # -- bookkeeping ----------------------------------------------------------------------
    def touch(self) -> None:
        self.last_active = time.monotonic()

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
            self.playing = False
            self._wake.notify_all()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        self.runs = []

    @property
    def main(self) -> Run:
        return self.runs[0]

    # -- runs -----------------------------------------------------------------------------
    def _new_run(self, planner: str, primary: bool) -> Run:
        sc = self.scenario
        if primary:
            sim = Simulation(sc, planner, self.params)
        else:
            try:  # a compare planner takes the shared parameters it knows
                sim = Simulation(sc, planner, self.params)
            except ParamError:
                sim = Simulation(sc, planner, {})
        return Run(planner, sim)

    def _rebuild_runs(self) -> None:
        names = [self.planner] + [p for p in self.compare if p != self.planner]
        self.runs = [self._new_run(n, i == 0) for i, n in enumerate(names)]
        self.run_version += 1
        self.message = ""
        self._pace = None

    def reset(self) -> None:
        """Back to the start of the current world, paused."""
        with self._lock:
            self.touch()
            self.playing = False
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
            params = {k: v for k, v in self.params.items()}
            try:
                run.sim.set_params(params, planner=name)
            except ParamError:
                params = {}
                run.sim.set_params({}, planner=name)
            run.planner = name
            self.planner, self.params = name, params
            self._store_planner_spec()

    def set_params(self, params: dict[str, Any]) -> None:
        """Planner parameters from the next step on; ParamError leaves everything as was."""
        with self._lock:
            self.touch()
            self.main.sim.set_params(params)  # raises before anything changes
            self.params = {**self.params, **params}
            for run in self.runs[1:]:
                try:
                    run.sim.set_params(params)
                except ParamError:
                    pass  # that planner has no such parameter
            self._store_planner_spec()

    def _store_planner_spec(self) -> None:
        spec = {"name": self.planner, "params": dict(self.params)}
        try:
            self.scenario = self.scenario.with_changes(planner=spec)
        except ScenarioError:
            pass  # a planner outside the file contract's list: keep the file as it was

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
            self.playing = False
            self._rebuild_runs()

    # -- the world ------------------------------------------------------------------------
    def _apply_world(self, scenario: Scenario, undoable: bool = True,
                     restart: bool = False) -> None:
        errs = scenario_cost_errors(scenario, self.limits)
        if errs:
            raise ScenarioError(errs)
        with self._lock:
            self.touch()
            if undoable:
                self._undo.append(self.scenario)
                del self._undo[:-MAX_UNDO]
            self.scenario = scenario
            self.world_version += 1
            if restart or not self.started:
                self.playing = self.playing and not restart
                self._rebuild_runs()
                return
            for i, run in enumerate(self.runs):
                if run.sim.k == 0:
                    self.runs[i] = self._new_run(run.planner, i == 0)
                elif not run.sim.done:
                    run.sim.set_scenario(scenario)  # from the next step, fields recomputed

    def _edit(self, **changes: Any) -> Scenario:
        """A validated copy of the world with top-level fields replaced, applied."""
        sc = self.scenario.with_changes(**changes)  # ScenarioError names the field
        self._apply_world(sc)
        return sc

    def _obstacles(self) -> list[dict[str, Any]]:
        return [o.model_dump(mode="json", exclude_none=True) for o in self.scenario.obstacles]

    def undo(self) -> bool:
        """Undo the last edit of the world; False when there is nothing to undo."""
        with self._lock:
            if not self._undo:
                return False
            prev = self._undo.pop()
            self._apply_world(prev, undoable=False)
            return True

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    def load(self, scenario: Scenario) -> None:
        """Replace the world (undoable); the runs restart from its start, paused."""
        with self._lock:
            self.planner = scenario.planner.name if scenario.planner.name in available() \
                else self.planner
            self.params = dict(scenario.planner.params)
            self._apply_world(scenario, restart=True)

    def load_bundled(self, name: str) -> None:
        """Replace the world by a bundled scenario, by name only (never a path)."""
        from server.bundled import UnknownScenario, bundled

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

    def new_world(self, width: float = 100.0, height: float = 100.0,
                  resolution: float = 0.5) -> None:
        self.load(blank_scenario(width, height, resolution))

    def dumps(self) -> str:
        """The current world in the file contract's format."""
        with self._lock:
            return dumps_scenario(self.scenario)

    def add_obstacle(self, obstacle: dict[str, Any]) -> int:
        """Append an obstacle (contract form); returns its index."""
        with self._lock:
            obs = self._obstacles() + [obstacle]
            if len(obs) > self.limits.max_obstacles:
                raise ScenarioError([f"obstacles: more than {self.limits.max_obstacles}"])
            self._edit(obstacles=obs)
            return len(obs) - 1

    def remove_obstacle(self, index: int) -> None:
        with self._lock:
            obs = self._obstacles()
            del obs[index]
            self._edit(obstacles=obs)

    def move_obstacle(self, index: int, dx: float, dy: float) -> None:
        """Translate obstacle `index` by (dx, dy) metres."""
        with self._lock:
            obs = self._obstacles()
            o = obs[index]
            if o["kind"] == "polygon":
                o["points"] = [[p[0] + dx, p[1] + dy] for p in o["points"]]
            elif o["kind"] == "circle":
                o["center"] = [o["center"][0] + dx, o["center"][1] + dy]
            else:
                o["origin"] = [o["origin"][0] + dx, o["origin"][1] + dy]
            self._edit(obstacles=obs)

    def set_velocity(self, index: int, vx: float, vy: float) -> None:
        """Constant velocity (m/s) of a polygon or circle; (0, 0) makes it static."""
        with self._lock:
            obs = self._obstacles()
            o = obs[index]
            if o["kind"] == "raster":
                raise ScenarioError([f"obstacles[{index}].velocity: a raster cannot move"])
            if vx == 0 and vy == 0:
                o.pop("velocity", None)
            else:
                o["velocity"] = [float(vx), float(vy)]
            self._edit(obstacles=obs)

    def set_start(self, x: float, y: float, heading: float | None = None) -> None:
        with self._lock:
            st = self.scenario.start
            h = st.heading if heading is None else float(heading)
            self._edit(start={"x": float(x), "y": float(y), "heading": h})

    def set_goal(self, x: float, y: float, tolerance: float | None = None) -> None:
        with self._lock:
            g = self.scenario.goal
            tol = g.tolerance if tolerance is None else float(tolerance)
            self._edit(goal={"x": float(x), "y": float(y), "tolerance": tol})

    def set_sensing(self, mode: str | None = None, sonar_range: float | None = None) -> None:
        with self._lock:
            s = self.scenario.sensing.model_dump(mode="json")
            if mode is not None:
                s["mode"] = mode
            if sonar_range is not None:
                s["sonar_range"] = float(sonar_range)
            self._edit(sensing=s)

    def brush_cell(self) -> float:
        m = self.scenario.map
        return max(m.resolution, min(m.width, m.height) / 100.0)

    def paint(self, points: list[tuple[float, float]], radius: float,
              erase: bool = False) -> bool:
        """Brush (or erase) raster cells within `radius` m of a stroke's points.

        Painting goes into one raster obstacle covering the map (created on first use);
        erasing clears cells of every raster obstacle. One stroke is one undoable edit.
        Returns False when nothing changed."""
        if not points:
            return False
        with self._lock:
            obs = self._obstacles()
            pts = np.asarray(points, float).reshape(-1, 2)
            changed = False
            m = self.scenario.map
            if not erase:
                layer = next((i for i, o in enumerate(obs) if o["kind"] == "raster"
                              and tuple(o["origin"]) == (0.0, 0.0)
                              and len(o["rows"][0]) * o["cell"] >= m.width - 1e-9
                              and len(o["rows"]) * o["cell"] >= m.height - 1e-9), None)
                if layer is None:
                    cell = self.brush_cell()
                    nx, ny = math.ceil(m.width / cell), math.ceil(m.height / cell)
                    obs.append({"kind": "raster", "origin": [0.0, 0.0], "cell": cell,
                                "rows": ["." * nx] * ny})
                    layer = len(obs) - 1
                targets = [layer]
            else:
                targets = [i for i, o in enumerate(obs) if o["kind"] == "raster"]
            for i in targets:
                o = obs[i]
                grid = np.array([list(r) for r in o["rows"]])
                ny, nx = grid.shape
                cell, (ox, oy) = o["cell"], o["origin"]
                cx = ox + (np.arange(nx) + 0.5) * cell
                cy = oy + (ny - 1 - np.arange(ny) + 0.5) * cell  # row 0 is the top
                X, Y = np.meshgrid(cx, cy)
                hit = np.zeros(grid.shape, bool)
                for px, py in pts:
                    hit |= (X - px) ** 2 + (Y - py) ** 2 <= radius**2
                if erase:
                    hit &= grid != "."
                    grid[hit] = "."
                else:
                    hit &= grid == "."
                    grid[hit] = "#"
                if hit.any():
                    changed = True
                    o["rows"] = ["".join(r) for r in grid]
            if not changed:
                return False
            self._edit(obstacles=obs)
            return True

    # -- running --------------------------------------------------------------------------
    def play(self) -> None:
        with self._lock:
            self.touch()
            if all(r.sim.done or r.error for r in self.runs):
                return
            self.playing = True
            self._pace = None
            self._ensure_thread()
            self._wake.notify_all()

    def pause(self) -> None:
        with self._lock:
            self.touch()
            self.playing = False

    def set_speed(self, speed: float) -> None:
        """Simulated seconds per wall second (math.inf: as fast as it goes)."""
        if not speed > 0:
            raise ValueError("speed: must be > 0")
        with self._lock:
            self.touch()
            self.speed = min(float(speed), self.limits.max_speed)
            self._pace = None

    def step_once(self) -> None:
        """One planner step of every run (pauses the run)."""
        with self._lock:
            self.touch()
            self.playing = False
            self._step_all()

    def _step_all(self) -> bool:
        """One planner step of every run still going; False when all have ended."""
        any_ran = False
        for i, run in enumerate(self.runs):
            if run.sim.done or run.error:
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
            self.playing = False
        return any_ran

    def _finish(self, run: Run) -> None:
        sim = run.sim
        st = run.status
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
                while not self.closed and not self.playing:
                    self._wake.wait(timeout=1.0)
                if self.closed:
                    return
                now = time.perf_counter()
                # pace on the runs still going: a finished main run must not let the
                # compare runs race ahead of the chosen speed
                going = [r.sim.t for r in self.runs if not (r.sim.done or r.error)]
                t_sim = max(going) if going else self.main.sim.t
                if self._pace is None:
                    self._pace = (now, t_sim)
                wall0, t0 = self._pace
                ahead = (t_sim - t0) / self.speed - (now - wall0)
                if ahead <= 0:
                    before = self.main.infeasible_steps
                    self._step_all()
                    newly_infeasible = self.main.infeasible_steps > before
                    wait = 0.0
                else:
                    newly_infeasible = False
                    wait = min(ahead, 0.05)
            if newly_infeasible:
                self._emit("infeasible")
            # release the lock (and the GIL) between steps so the view and the REST API
            # are never starved, even at "max" speed
            time.sleep(wait if wait > 0 else 0.0005)

    # -- what the view reads ----------------------------------------------------------------
    def frame(self) -> dict[str, Any]:
        """A consistent snapshot of everything that moves, for one rendered frame."""
        with self._lock:
            runs = []
            for run in self.runs:
                s = run.sim.state
                pred = run.last.decision.predicted if run.last is not None else None
                runs.append({
                    "planner": run.planner, "x": s.x, "y": s.y, "heading": s.psi, "u": s.u,
                    "t": run.sim.t, "status": run.status, "k": run.sim.k,
                    "predicted": None if pred is None else np.array(pred[:, :2]),
                    "trail_len": len(run.sim.trajectory.x),
                })
            return {"runs": runs, "t": self.main.sim.t, "playing": self.playing,
                    "speed": self.speed, "since_step": time.perf_counter() - self.last_step_wall,
                    "planner_dt": float(getattr(self.main.sim, "planner_dt", 0.1)),
                    "world_version": self.world_version, "run_version": self.run_version,
                    "steps": self.steps_taken, "message": self.message}

    def trail(self, index: int, max_points: int = 2000) -> np.ndarray:
        """The run's (x, y) path so far, thinned to at most `max_points` (n, 2)."""
        with self._lock:
            tr = self.runs[index].sim.trajectory
            xy = np.column_stack([tr.x, tr.y])
        if len(xy) > max_points:
            idx = np.linspace(0, len(xy) - 1, max_points).round().astype(int)
            xy = xy[idx]
        return xy

    def readouts(self) -> dict[str, Any]:
        """Live numbers of the main run."""
        with self._lock:
            run = self.main
            sim = run.sim
            s = sim.state
            g = self.scenario.goal
            d = run.last.decision if run.last else None
            return {
                "t": sim.t, "speed": s.u, "distance_to_goal": math.hypot(s.x - g.x, s.y - g.y),
                "h": d.h if d else float("nan"), "t_c": d.t_c if d else float("nan"),
                "min_clearance": sim.min_clearance, "solver_status": d.solver_status if d
                else "-", "fallback": d.fallback if d else None,
                "step_ms": run.last.planner_ms if run.last else float("nan"),
                "status": run.status, "planner": run.planner, "k": sim.k,
                "infeasible_steps": run.infeasible_steps, "error": run.error,
            }

    def history(self, index: int = 0) -> tuple[list[float], ...]:
        with self._lock:
            r = self.runs[index]
            return (list(r.hist_t), list(r.hist_speed), list(r.hist_h),
                    list(r.hist_clearance))

    def job_request(self) -> dict[str, Any]:
        """The body of `POST /api/jobs` that runs this world with this session's planners."""
        with self._lock:
            planners = list(dict.fromkeys(r.planner for r in self.runs))
            return {"scenario": self.scenario.model_dump(mode="json"), "planners": planners}

    def metrics_table(self) -> list[dict[str, Any]]:
        """One row of metrics per run (the compare table)."""
        rows = []
        with self._lock:
            for run in self.runs:
                sim = run.sim
                row: dict[str, Any] = {"planner": run.planner, "status": run.status,
                                       "t": sim.t, "path_length": sim.path_length,
                                       "min_clearance": sim.min_clearance,
                                       "infeasible_steps": run.infeasible_steps, "steps": sim.k}
                if sim.k > 0:
                    try:
                        m = sim.result().metrics.to_dict()
                        row.update({k: m[k] for k in ("path_length", "min_clearance",
                                                      "travel_time", "step_time_ms")
                                    if k in m})
                    except Exception:
                        pass
                rows.append(row)
        return rows

    def field(self, index: int = 0) -> FieldSnapshot:
        """The run's arrival-time and barrier fields now (moving obstacles included)."""
        with self._lock:
            return self.runs[index].sim.field_snapshot()

    def known_version(self, index: int = 0) -> int:
        with self._lock:
            return self.runs[index].sim.sonar.known.version

    def peek_candidates(self, index: int = 0) -> dict[str, Any]:
        """Every candidate rollout the planner would weigh at the current (paused) state,
        with whether it meets the barrier (CBF) and no-reversing constraints.

        The run is not advanced. Raises ParamError for planners that sample no
        candidates."""
        with self._lock:
            run = self.runs[index]
            sim = run.sim
            s = sim.state
            pl = sim.planner
            if not hasattr(pl, "inspect"):
                raise ParamError(
                    f"{sim.planner_name} does not sample candidate rollouts; "
                    "choose an MPC planner for this view")
            obs = Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known,
                              list(sim.sonar.tracked), *sim.command)
            dec = pl.inspect(obs)  # the run's own planner and fields: no new fast march
        c = dec.candidates or {}
        return {"x": np.asarray(c.get("x", [])), "y": np.asarray(c.get("y", [])),
                "cbf_ok": np.asarray(c.get("cbf_ok", []), bool),
                "no_reversing_ok": np.asarray(c.get("no_reversing_ok", []), bool),
                "chosen": c.get("chosen"), "u": c.get("u", []), "r": c.get("r", []),
                "cbf_margin": c.get("cbf_margin", []), "cost": c.get("cost", []),
                "t": sim.t, "u_cmd": dec.u, "r_cmd": dec.r}


class SessionLimitError(RuntimeError):
    """No room for another session."""


class SessionManager:
    """All live sessions: bounded in number, idle ones closed by a reaper thread."""

    def __init__(self, default_scenario: Scenario | Callable[[], Scenario] | None = None, *,
                 max_sessions: int = 16, idle_timeout_s: float = 30 * 60,
                 limits: SessionLimits | None = None):
        self._default = default_scenario
        self.max_sessions = max_sessions
        self.idle_timeout_s = idle_timeout_s
        self.limits = limits or SessionLimits()
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._reaper: threading.Thread | None = None

    def _default_scenario(self) -> Scenario:
        d = self._default
        if d is None:
            return load_scenario("narrow-waterway")
        return d() if callable(d) else d

    def create(self, scenario: Scenario | None = None) -> Session:
        with self._lock:
            if len(self._sessions) >= self.max_sessions:
                raise SessionLimitError(
                    f"the server already runs {self.max_sessions} live sessions; "
                    "close a tab or try again later")
            s = Session(scenario or self._default_scenario(), self.limits)
            self._sessions[s.id] = s
            return s

    def get(self, session_id: str) -> Session:
        return self._sessions[session_id]

    def list(self) -> list[Session]:
        return list(self._sessions.values())

    def close(self, session_id: str) -> None:
        with self._lock:
            s = self._sessions.pop(session_id, None)
        if s is not None:
            s.close()

    def close_idle(self, now: float | None = None) -> list[str]:
        """Close sessions idle for longer than idle_timeout_s (playing counts as active)."""
        now = time.monotonic() if now is None else now
        stale = [s.id for s in self.list()
                 if not s.playing and now - s.last_active > self.idle_timeout_s]
        for sid in stale:
            self.close(sid)
        return stale

    def start(self, interval_s: float = 30.0) -> None:
        def reap():
            while not self._stop.wait(interval_s):
                self.close_idle()

        self._reaper = threading.Thread(target=reap, name="session-reaper", daemon=True)
        self._reaper.start()

    def stop(self) -> None:
        self._stop.set()
        for sid in list(self._sessions):
            self.close(sid)
        if self._reaper is not None:
            self._reaper.join(timeout=2.0)
