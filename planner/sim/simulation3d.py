"""The closed loop in a 3D world (issue 22): `Simulation` with depth.

The loop, its bounds, the metrics and the result row are `Simulation`'s; what differs:
the world (planner/sim/world3d.py), the 3D sonar (range and vertical aperture), the
3D planner (`make_planner` picks the one registered for depth, or refuses the name),
the observation (height, vertical speed, the current's vertical part) and the plant:
the 2D plant's surge and yaw (the same compiled substeps) plus the heave
(planner/vehicle/heave.py), the goal reached within its tolerance in 3D. The
trajectory adds `z` and `w`; the metrics add `min_depth_clearance`.

`make_simulation(scenario, ...)` is the one constructor for a scenario of either kind.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.planners.base import HasFields, Observation, WorldSpec, make_planner
from planner.sensing.sonar3d import Sonar3D
from planner.sim.simulation import Simulation, StepRecord, Trajectory
from planner.sim.world3d import World3D
from planner.vehicle.dynamics import Dynamics, VehicleState, VelocityTracker
from planner.vehicle.heave import W_MAX, W_RATE, Heave, HeaveState, heave_steps
from planner.vehicle.plant import Plant
from planner.world.currents import at as current_at
from planner.world.currents import make_current
from planner.world.grid3d import Grid3D


def make_simulation(scenario, planner: str | None = None,
                    params: dict[str, Any] | None = None) -> Simulation:
    """The simulation of a scenario: `Simulation3D` for a 3D world, else `Simulation`."""
    if scenario.is_3d:
        return Simulation3D(scenario, planner, params)
    return Simulation(scenario, planner, params)


def vertical_current(scenario) -> float:
    """The current's vertical part (m/s): a uniform current's third component, else 0."""
    cur = scenario.environment.current
    if cur is not None and cur.kind == "uniform" and len(cur.velocity) > 2:
        return float(cur.velocity[2])
    return 0.0


def heave_of(scenario) -> Heave:
    v = scenario.vehicle
    return Heave(W_MAX if v.w_max is None else v.w_max,
                 W_RATE if v.w_rate is None else v.w_rate)


@dataclass
class Trajectory3D(Trajectory):
    z: list[float] = field(default_factory=list)
    w: list[float] = field(default_factory=list)

    def append3(self, t: float, s: VehicleState, z: float, w: float) -> None:
        self.append(t, s)
        self.z.append(z)
        self.w.append(w)

    def to_dict(self) -> dict[str, list[float]]:
        return {**super().to_dict(), "z": list(self.z), "w": list(self.w)}


@dataclass
class StepRecord3D(StepRecord):
    z: float = 0.0
    w: float = 0.0
    depth_clearance: float = math.inf

    def to_dict(self, predicted: bool = True) -> dict[str, Any]:
        out = super().to_dict(predicted)
        out.update(z=self.z, w=self.w, w_cmd=self.decision.w,
                   depth_clearance=_num(self.depth_clearance))
        return out


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass
class FieldSnapshot3D:
    """Fields on the 3D node grid (nz, ny, nx): arrival time T (m; None when not asked
    for), barrier h (movers at time t included), known obstacle nodes."""

    grid: Grid3D
    arrival_time: np.ndarray | None
    barrier: np.ndarray
    known: np.ndarray
    d_clip: float
    t: float


class Simulation3D(Simulation):
    """One run of a planner in a 3D world (the loop of `Simulation`)."""

    def __init__(self, scenario, planner: str | None = None,
                 params: dict[str, Any] | None = None, world: World3D | None = None):
        self.scenario = scenario
        self.world = world or World3D.build(scenario)
        self.heave = heave_of(scenario)
        self.planner_name = planner or scenario.planner.name
        overrides = dict(scenario.planner.params) if planner in (None, scenario.planner.name) \
            else {}
        overrides.update(params or {})
        self.params = overrides
        self.planner = self._make_planner()
        self._field_planner = None
        self._known_count: tuple = (None, 0)
        self.sim_dt = scenario.simulation.dt
        self.current = make_current(scenario.environment.current)
        self.current_z = vertical_current(scenario)
        self.sonar = self._make_sonar()
        self.mover_tracker = None
        self.velocity_errors: list[float] = []
        me = scenario.simulation.model_error
        self.plant = Plant(Dynamics().with_model_error(me.mass, me.damping),
                           VelocityTracker(Dynamics()), self.current, scenario.goal,
                           self.sim_dt)
        st = scenario.start
        self.state = VehicleState(st.x, st.y, st.heading)
        self.depth_state = HeaveState(st.z)
        self.command = (0.0, 0.0)
        self.w_command = 0.0
        self.t = 0.0
        self.k = 0
        self.trajectory = Trajectory3D()
        self.trajectory.append3(0.0, self.state, st.z, 0.0)
        self.records: list[StepRecord] = []
        self.path_length = 0.0
        self.status = "running"
        self.min_clearance, _, self.min_depth_clearance = self.world.clearance(
            np.array([[st.x, st.y, st.z]]), np.zeros(1))

    def _make_planner(self):
        sc = self.scenario
        spec = WorldSpec(self.world.grid, (sc.goal.x, sc.goal.y, sc.goal.z),
                         sc.goal.tolerance, sc.map.width, sc.map.height, sc.simulation.seed,
                         heave=self.heave)
        planner = make_planner(self.planner_name, self.params, spec)
        self.planner_dt = float(planner.params.dt)
        self.n_sub = max(1, int(round(self.planner_dt / sc.simulation.dt)))
        return planner

    def _make_sonar(self) -> Sonar3D:
        sens = self.scenario.sensing
        aperture = math.pi / 2 if sens.vertical_aperture is None else sens.vertical_aperture
        return Sonar3D(self.world.cspace, self.world.cspace_movers, sens.mode,
                       sens.sonar_range, sens.sonar_period, aperture)

    def tracked_movers(self) -> list:
        return list(self.sonar.tracked)

    def observation(self) -> Observation:
        s, d = self.state, self.depth_state
        return Observation(self.t, s.x, s.y, s.psi, s.u, s.r, self.sonar.known,
                           self.tracked_movers(), *self.command,
                           current=current_at(self.current, s.x, s.y), z=d.z, w=d.w,
                           w_prev=self.w_command, current_z=self.current_z)

    def set_scenario(self, scenario) -> None:
        raise NotImplementedError("live edits of a 3D world are the 3D view's (issue 22, "
                                  "point 5)")

    def distance_to_goal(self) -> float:
        s = self.state
        return self.world.distance_to_goal(s.x, s.y, self.depth_state.z)

    def step(self) -> StepRecord:
        if self.done:
            raise RuntimeError("the run has ended")
        s, d = self.state, self.depth_state
        self.sonar.scan(s.x, s.y, d.z, self.t)
        obs = self.observation()
        t0 = time.perf_counter()
        dec = self.planner.step(obs)
        planner_ms = (time.perf_counter() - t0) * 1e3
        self.command = (dec.u, dec.r)
        self.w_command = dec.w
        t_start = self.t
        s, d, reached, xyz, tt, ws = self._track(s, d, dec.u, dec.r, dec.w)
        self.t = round(self.t, 9)
        clearance, hit, depth = self.world.clearance(xyz, tt)
        self.min_clearance = min(self.min_clearance, clearance)
        self.min_depth_clearance = min(self.min_depth_clearance, depth)
        rec = StepRecord3D(self.k, t_start, obs.x, obs.y, obs.psi, obs.u, obs.r, dec,
                           planner_ms, clearance, self._known_cells(obs.known),
                           [m.index for m in obs.tracks], obs.z, obs.w, depth)
        self.records.append(rec)
        self.state, self.depth_state = s, d
        self.k += 1
        self.trajectory.append3(self.t, s, d.z, d.w)
        if hit:
            self.status = "collided"
        elif reached:
            self.status = "reached"
        elif self.t >= self.scenario.simulation.max_time - 1e-9:
            self.status = "timeout"
        return rec

    def _track(self, s: VehicleState, d: HeaveState, u_ref: float, r_ref: float,
               w_ref: float):
        """One planner step of the plant: surge and yaw by the 2D plant (its compiled
        substeps), the heave beside them, the goal reached within its tolerance in 3D.
        Returns (state, heave state, reached, points (m, 3), times (m,), vertical speeds
        (m,))."""
        n = self.n_sub
        hs, zs, ws = heave_steps(d, w_ref, n, self.sim_dt, self.heave, self.current_z)
        g = self.scenario.goal

        def at_goal(x: float, y: float, i: int) -> bool:
            return math.sqrt((x - g.x) ** 2 + (y - g.y) ** 2 + (zs[i] - g.z) ** 2) \
                <= g.tolerance

        mo = self.plant.track(s, self.t, 0.0, u_ref, r_ref, n, at_goal)
        done = len(mo.times) - 1
        if done < n:  # the heave up to the substep that reached the goal
            hs, zs, ws = heave_steps(d, w_ref, done, self.sim_dt, self.heave,
                                     self.current_z)
        xyz = np.column_stack([mo.xy, zs[:done + 1]])
        length = self.path_length
        for dx, dy, dzz in np.diff(xyz, axis=0).tolist():
            length += math.sqrt(dx * dx + dy * dy + dzz * dzz)
        self.path_length, self.t = length, mo.t
        return mo.state, hs, mo.reached, xyz, mo.times, ws[:done + 1]

    def field_snapshot(self, t: float | None = None, arrival: bool = True
                       ) -> FieldSnapshot3D:
        """The planner's 3D arrival time (not with `arrival=False`) and barrier at time t
        (default: now), moving obstacles included."""
        t = self.t if t is None else t
        pl = self.planner
        if not isinstance(pl, HasFields):  # (every 3D planner has fields)
            raise TypeError(f"{self.planner_name}: no fields to show")
        if pl.barrier is None or pl.arrival is None:
            pl.update_fields(self.observation())
        g = self.world.grid
        b = pl.barrier
        if b.movers:
            X, Y, Z = g.mesh()
            h = b.evaluate(X, Y, Z, t)
        else:
            h = b.h
        return FieldSnapshot3D(g, pl.arrival.complete().T if arrival else None, h,
                               self.sonar.known.occ, b.d_clip, t)
