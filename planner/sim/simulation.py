"""The closed loop: sonar, planner, PID tracking and dynamics, yielding step records.

The planner runs every `planner dt` (0.1 s by default); between planner steps the
dynamics and the velocity tracker step at `simulation.dt` (0.01 s). The loop is
deterministic for a scenario and seed and stops when the goal is reached, on a
collision, or at `simulation.max_time`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.contract.scenario import Scenario
from planner.planners.base import (
    DEFAULT_PLANNER,
    Decision,
    HasFields,
    Observation,
    WorldSpec,
    make_planner,
)
from planner.sensing.sonar import Sonar
from planner.sensing.tracking import MoverTracker
from planner.sim.metrics import Metrics, summarise
from planner.vehicle.dynamics import Dynamics, VehicleState, VelocityTracker
from planner.vehicle.plant import Plant
from planner.world.clearance import MovingClearance, static_clearance
from planner.world.currents import at as current_at
from planner.world.currents import make_current
from planner.world.geometry import (
    StaticGeometry,
    grow_moving,
    grow_static,
    moving_obstacles,
    static_union,
)
from planner.world.grid import Grid, Raster, rasterise


@dataclass
class StepRecord:
    """One planner step: the state when the planner was called and its decision."""

    k: int
    t: float
    x: float
    y: float
    heading: float
    u: float
    r: float
    decision: Decision
    planner_ms: float
    clearance: float  # exact distance to the nearest obstacle over this step's motion
    known_cells: int
    tracked: list[int]

    def to_dict(self, predicted: bool = True) -> dict[str, Any]:
        d = self.decision
        out = {
            "k": self.k, "t": self.t, "x": self.x, "y": self.y, "heading": self.heading,
            "u": self.u, "r": self.r, "u_cmd": d.u, "r_cmd": d.r,
            "solver": d.solver, "solver_status": d.solver_status, "iterations": d.iterations,
            "cbf_margin": _num(d.cbf_margin), "no_reversing_margin": _num(d.no_reversing_margin),
            "h": _num(d.h), "t_c": _num(d.t_c), "fallback": d.fallback,
            "field_updated": d.field_updated, "field_ms": d.field_ms,
            "planner_ms": self.planner_ms, "clearance": _num(self.clearance),
            "known_cells": self.known_cells, "tracked": self.tracked,
        }
        if predicted:
            out["predicted"] = d.predicted.tolist()
        return out


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass
class World:
    """A scenario prepared for simulation: grid, raster, exact geometry, movers.

    `geometry`, `raster` and `movers` are the true obstacles; `cspace` and
    `cspace_movers` are them grown by the hull radius (`vehicle.radius`, the
    configuration space), which is what the sonar reports and the planner's fields are
    built on. With the paper's point vehicle (radius 0) they are the same objects."""

    scenario: Scenario
    grid: Grid
    geometry: StaticGeometry
    raster: Raster
    movers: list
    hull: float = 0.0
    cspace: Raster | None = None
    cspace_movers: list | None = None

    def __post_init__(self) -> None:
        if self.cspace is None:
            self.cspace = self.raster
        if self.cspace_movers is None:
            self.cspace_movers = self.movers
        self._static = static_clearance(self.geometry)  # None: shapely per call
        self._moving = MovingClearance(self.movers)

    @classmethod
    def build(cls, scenario: Scenario) -> World:
        if scenario.is_3d:
            raise ValueError("a 3D world (map.depth): planner.sim.simulation3d.make_simulation")
        m = scenario.map
        grid = Grid.for_map(m.width, m.height, m.resolution)
        geometry = static_union(scenario)
        raster = rasterise(geometry, grid)
        movers = moving_obstacles(scenario)
        hull = scenario.vehicle.radius
        if hull <= 0:
            return cls(scenario, grid, geometry, raster, movers)
        cspace = rasterise(grow_static(geometry, hull), grid)
        return cls(scenario, grid, geometry, raster, movers, hull, cspace,
                   [grow_moving(mv, hull) for mv in movers])

    def clearance(self, xy: np.ndarray, t: np.ndarray) -> tuple[float, bool]:
        """Exact distance from the hull along a short polyline (n, 2) of its centre at
        times t to every obstacle, and whether the hull ever overlaps one (a collision:
        for the point vehicle, a point strictly inside)."""
        g = self.geometry
        best = math.inf
        hit = False
        if self._static is not None:
            best, hit = self._static.polyline(xy)
        elif not g.empty:
            hit = bool(g.inside(xy[:, 0], xy[:, 1]).any())
            best = g.polyline_distance(xy)
        moving = self._moving.distance(xy, t)  # inf without movers
        hit = hit or moving < 0
        best = min(best, moving) - self.hull
        hit = hit or best < 0
        return (0.0 if hit else max(best, 0.0)), hit


@dataclass
class Trajectory:
    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    u: list[float] = field(default_factory=list)
    r: list[float] = field(default_factory=list)

    def append(self, t: float, s: VehicleState) -> None:
        self.t.append(t)
        self.x.append(s.x)
        self.y.append(s.y)
        self.heading.append(s.psi)
        self.u.append(s.u)
        self.r.append(s.r)

    def to_dict(self) -> dict[str, list[float]]:
        return {k: list(getattr(self, k)) for k in ("t", "x", "y", "heading", "u", "r")}


@dataclass
class FieldSnapshot:
    """Fields on the node grid (ny, nx): arrival time T (m; None when not asked for),
    barrier h, known cells."""

    grid: Grid
    arrival_time: np.ndarray | None
    barrier: np.ndarray
    known: np.ndarray
    d_clip: float
    t: float


@dataclass
class RunResult:
    metrics: Metrics
    trajectory: Trajectory
    records: list[StepRecord]


class Simulation:
    """One run of one planner on one scenario. Iterate `steps()` for live records."""

    def __init__(self, scenario: Scenario, planner: str | None = None,
                 params: dict[str, Any] | None = None, world: World | None = None):
        self.scenario = scenario
        self.world = world or World.build(scenario)
        self.planner_name = planner or scenario.planner.name
        overrides = dict(scenario.planner.params) if planner in (None, scenario.planner.name) \
            else {}
        overrides.update(params or {})
        self.params = overrides
        self.planner = self._make_planner()
        self._field_planner = None  # fields shown for planners that have none
        self._known_count: tuple = (None, 0)  # (the KnownMap counted, its obstacle nodes)
        self.sim_dt = scenario.simulation.dt
        self.current = make_current(scenario.environment.current)
        self.sonar = self._make_sonar()
        self.mover_tracker = self._make_mover_tracker()
        self.velocity_errors: list[float] = []  # |v estimate - v true| of tracks, m/s
        me = scenario.simulation.model_error  # the plant differs; the tracker keeps nominal
        cap = scenario.vehicle.thrust_max  # the thruster's cap: plant and tracker alike
        nominal = Dynamics() if cap is None else Dynamics(fx_max=cap)
        self.plant = Plant(nominal.with_model_error(me.mass, me.damping),
                           VelocityTracker(nominal), self.current, scenario.goal,
                           self.sim_dt)
        st = scenario.start
        self.state = VehicleState(st.x, st.y, st.heading)
        self.command = (0.0, 0.0)  # the last velocity reference sent to the tracker
        self.t = 0.0
        self.k = 0
        self.trajectory = Trajectory()
        self.trajectory.append(0.0, self.state)
        self.records: list[StepRecord] = []
        self.path_length = 0.0
        self.status = "running"
        self.min_clearance, _ = self.world.clearance(np.array([[st.x, st.y]]), np.zeros(1))

    def _make_planner(self):
        sc = self.scenario
        spec = WorldSpec(
            self.world.grid, (sc.goal.x, sc.goal.y), sc.goal.tolerance,
            sc.map.width, sc.map.height, sc.simulation.seed,
        )
        planner = make_planner(self.planner_name, self.params, spec)
        self.planner_dt = float(planner.params.dt)
        self.n_sub = max(1, int(round(self.planner_dt / self.scenario.simulation.dt)))
        return planner

    def _make_sonar(self) -> Sonar:
        sens = self.scenario.sensing
        return Sonar(self.world.cspace, self.world.cspace_movers, sens.mode, sens.sonar_range,
                     sens.sonar_period, sens.noise, self.scenario.simulation.seed)

    def _make_mover_tracker(self) -> MoverTracker | None:
        if not self.scenario.sensing.track_movers:
            return None
        return MoverTracker({m.index: m for m in self.world.cspace_movers})

    def tracked_movers(self) -> list:
        """The moving obstacles as the planner knows them: given, or estimated."""
        if self.mover_tracker is None:
            return list(self.sonar.tracked)
        return self.mover_tracker.tracks()

    def observation(self) -> Observation:
        """What the planner sees at the current state: the pose and speeds, the known map,
        the movers as it knows them, the last command and the water current at the
        vehicle (the one place a step's, a field refresh's and an inspection's input is
        built)."""
        s = self.state
        return Observation(self.t, s.x, s.y, s.psi, s.u, s.r, self.sonar.known,
                           self.tracked_movers(), *self.command,
                           current=current_at(self.current, s.x, s.y))

    def set_params(self, params: dict[str, Any], planner: str | None = None) -> None:
        """New planner parameters (or planner) from the next step on; the vehicle keeps
        its state. Raises ParamError, leaving the run untouched, on a bad value."""
        merged = {**self.params, **params} if planner in (None, self.planner_name) else params
        old = (self.planner_name, self.params, self.planner_dt, self.n_sub)
        self.planner_name, self.params = planner or self.planner_name, merged
        try:
            self.planner = self._make_planner()
        except Exception:
            self.planner_name, self.params, self.planner_dt, self.n_sub = old
            raise

    def set_scenario(self, scenario: Scenario) -> None:
        """An edited world from the next step on (obstacles, goal, sensing); the vehicle
        keeps its state and time, obstacle cells it had seen stay known."""
        known = self.sonar.known.occ
        self.scenario = scenario
        self.world = World.build(scenario)
        self.current = make_current(scenario.environment.current)
        self.plant.retarget(self.current, scenario.goal)  # either may have changed
        self.planner = self._make_planner()
        self._field_planner = None
        self.sonar = self._make_sonar()
        self.mover_tracker = self._make_mover_tracker()
        if known.shape == self.world.cspace.occ.shape and scenario.sensing.mode == "local":
            self.sonar.reveal(known & self.world.cspace.occ)
        self.sonar.scan(self.state.x, self.state.y, self.t, force=True)

    def stop(self, status: str) -> None:
        """End the run early with this status (e.g. "wall-timeout", "cancelled")."""
        if not self.done:
            self.status = status

    @property
    def done(self) -> bool:
        return self.status != "running"

    def _known_cells(self, known) -> int:
        """Known obstacle nodes, counted once per known map (not an O(map) sum a step)."""
        if self._known_count[0] is not known:
            self._known_count = (known, int(np.count_nonzero(known.occ)))
        return self._known_count[1]

    def distance_to_goal(self) -> float:
        """The vehicle's distance to the goal's centre now, metres."""
        g, s = self.scenario.goal, self.state
        return math.hypot(s.x - g.x, s.y - g.y)

    def step(self) -> StepRecord:
        """One planner step and the dynamics up to the next one."""
        if self.done:
            raise RuntimeError("the run has ended")
        s = self.state
        self.sonar.scan(s.x, s.y, self.t)
        if self.mover_tracker is not None:
            self.mover_tracker.update(self.t, self.sonar.detect_movers(s.x, s.y, self.t))
            truth = {m.index: m.velocity for m in self.world.movers}
            self.velocity_errors += self.mover_tracker.velocity_errors(truth)
        obs = self.observation()
        t0 = time.perf_counter()
        dec = self.planner.step(obs)
        planner_ms = (time.perf_counter() - t0) * 1e3
        self.command = (dec.u, dec.r)
        t_start = self.t
        if dec.path is not None:  # a geometric planner's path, followed at speed u
            mo = self.plant.follow_path(s, self.t, self.path_length, dec.path, dec.u,
                                        self.n_sub)
        else:  # the PI tracker and the dynamics (compiled substeps, or Python's)
            mo = self.plant.track(s, self.t, self.path_length, dec.u, dec.r, self.n_sub)
        s, reached, xy, tt = mo.state, mo.reached, mo.xy, mo.times
        self.path_length, self.t = mo.length, round(mo.t, 9)
        clearance, hit = self.world.clearance(xy, tt)
        self.min_clearance = min(self.min_clearance, clearance)
        rec = StepRecord(self.k, t_start, obs.x, obs.y, obs.psi, obs.u, obs.r, dec,
                         planner_ms, clearance, self._known_cells(obs.known),
                         [m.index for m in obs.tracks])
        self.records.append(rec)
        self.state = s
        self.k += 1
        self.trajectory.append(self.t, s)
        if hit:
            self.status = "collided"
        elif reached:
            self.status = "reached"
        elif self.t >= self.scenario.simulation.max_time - 1e-9:
            self.status = "timeout"
        return rec

    def field_snapshot(self, t: float | None = None, arrival: bool = True) -> FieldSnapshot:
        """The planner's arrival time (not with `arrival=False`: a lazy one costs a march)
        and barrier on the grid at time t (default: now), moving obstacles included;
        planners without fields get those of `DEFAULT_PLANNER` (MPC-FMCBF, its
        defaults)."""
        t = self.t if t is None else t
        pl = self.planner
        refresh = not isinstance(pl, HasFields) or pl.barrier is None or pl.arrival is None
        if not isinstance(pl, HasFields):  # a geometric planner: show the default's
            if self._field_planner is None:  # (the paper's method), from the registry
                self._field_planner = make_planner(DEFAULT_PLANNER, {}, pl.world)
            pl = self._field_planner
        if refresh:
            pl.update_fields(self.observation())
        g = self.world.grid
        h = pl.barrier.on_grid(t) if pl.barrier.movers else pl.barrier.h
        return FieldSnapshot(g, pl.arrival.complete().T if arrival else None, h,
                             self.sonar.known.occ, pl.barrier.d_clip, t)

    def steps(self) -> Iterator[StepRecord]:
        while not self.done:
            yield self.step()

    def step_bound(self) -> int:
        """The most planner steps a run can take: `max_time` at one planner step each."""
        return math.ceil(self.scenario.simulation.max_time / (self.n_sub * self.sim_dt)) + 1

    def run(self, progress: Callable[[StepRecord], None] | None = None,
            should_stop: Callable[[], bool] | None = None,
            wall_limit_s: float | None = None) -> RunResult:
        """Step to the end (the library's one run loop; planner/sim/run.py `run_to_end` builds
        a result row on it): the goal, a collision or `max_time` (status "timeout"), or
        earlier: after `wall_limit_s` of wall clock ("wall-timeout"), at the step bound
        ("step-limit", a guard), or when `should_stop()`, polled every step, is true
        ("cancelled"). `progress(record)` is called after every step."""
        t_wall = time.perf_counter()
        limit = self.step_bound()
        while not self.done:
            if should_stop is not None and should_stop():
                self.stop("cancelled")
            elif wall_limit_s is not None and time.perf_counter() - t_wall > wall_limit_s:
                self.stop("wall-timeout")
            elif self.k >= limit:
                self.stop("step-limit")
            else:
                rec = self.step()
                if progress is not None:
                    progress(rec)
        return self.result(time.perf_counter() - t_wall)

    def result(self, wall_s: float | None = None) -> RunResult:
        metrics = summarise(self, wall_s)
        return RunResult(metrics, self.trajectory, self.records)


def run(scenario: Scenario, planner: str | None = None, params: dict[str, Any] | None = None,
        progress=None) -> RunResult:
    """Run a scenario to the end; `progress(record)` is called after every step."""
    return Simulation(scenario, planner, params).run(progress)
