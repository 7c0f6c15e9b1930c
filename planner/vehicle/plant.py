"""The plant: the vehicle in the water between two planner steps.

`Plant.track` runs the PI velocity tracker and the Table 2 dynamics (with the
scenario's model error) at `simulation.dt` for one planner step, drifting with the
current: compiled (planner/vehicle/_kernel.py `substeps`) unless numba is missing or
the current is sampled, else `track_python`, the reference, the same to the bit.
`Plant.follow_path` is the geometric planners' kinematic path following. The
simulation (planner/sim/simulation.py) keeps the loop, the clock and the records; the
plant keeps the tracker's integrals and the compiled inputs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from planner import kernels
from planner.vehicle.dynamics import Dynamics, VehicleState, VelocityTracker, integrate
from planner.world.currents import at as current_at


class Goal(Protocol):
    """The goal disc the motion stops in (the scenario's `goal`)."""

    x: float
    y: float
    tolerance: float


AtGoal = Callable[[float, float, int], bool]  # (x, y, substep) -> in the goal


@dataclass
class Motion:
    """One planner step of motion: the state and clock at its end, the path length
    travelled so far, whether it ended in the goal disc, and every pose it passed
    (m, 2) with their times (m,), the first the step's start."""

    state: VehicleState
    t: float
    length: float
    reached: bool
    xy: np.ndarray
    times: np.ndarray


class Plant:
    """The tracker, the dynamics and the current for one run (see the module)."""

    def __init__(self, dyn: Dynamics, tracker: VelocityTracker, current: Any, goal: Goal,
                 dt: float):
        self.dyn = dyn  # the plant's model (with the model error); the tracker's is nominal
        self.tracker = tracker
        self.dt = dt
        self.retarget(current, goal)

    def retarget(self, current: Any, goal: Goal) -> None:
        """An edited world's current and goal from the next step on (the tracker keeps
        its integrals)."""
        self.current, self.goal = current, goal
        self._substeps: tuple | None = None  # the compiled substeps' inputs, () for Python

    @property
    def compiled(self) -> bool:
        """Whether `track` runs the compiled substeps (decided on its first call)."""
        return bool(self._inputs())

    def use_python(self) -> None:
        """Run the Python reference substeps from now on (tests compare the two)."""
        self._substeps = ()

    def _inputs(self) -> tuple:
        if self._substeps is None:  # () for the Python substeps
            if not kernels.available():
                self._substeps = ()
            elif not kernels.ready("vehicle"):  # the reference until the compiled kernels are
                return ()  # ready (planner/kernels.py), then decided again
            else:
                _vehicle_kernel = kernels.module("planner.vehicle._kernel")
                self._substeps = _vehicle_kernel.inputs(self.dyn, self.tracker, self.current,
                                                        self.goal)
        return self._substeps

    def track(self, s: VehicleState, t: float, length: float, u_ref: float, r_ref: float,
              n: int, at_goal: AtGoal | None = None) -> Motion:
        """The PI tracker and the dynamics for n sim steps (fewer at the goal) from state
        s at time t, `length` metres travelled so far, drifting with the current.
        `at_goal(x, y, i)`: whether the pose after substep i is in the goal, for a goal
        that is more than its disc (a 3D world's ball: planner/sim/simulation3d.py); the
        motion stops only inside the disc all the same."""
        inputs = self._inputs()
        if not inputs:
            return self.track_python(s, t, length, u_ref, r_ref, n, at_goal)
        kernel, plant, tracker, current, goal = inputs
        g = self.goal
        gx, gy, tol = g.x, g.y, g.tolerance
        xy, times = np.empty((n + 1, 2)), np.empty(n + 1)
        work = np.array([s.x, s.y, s.psi, s.u, s.r, self.tracker.iu, self.tracker.ir])
        done, reached = 0, False
        while done < n and not reached:  # the kernel stops early only near the goal
            done += kernel(work, float(u_ref), float(r_ref), n - done, plant, tracker,
                           self.dt, current, goal, t, xy, times, done)
            x, y, psi, u, r, self.tracker.iu, self.tracker.ir = work.tolist()
            t = float(times[done])
            reached = (math.hypot(x - gx, y - gy) <= tol if at_goal is None
                       else at_goal(x, y, done))
        pts = xy[:done + 1].tolist()
        for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
            length += math.hypot(x1 - x0, y1 - y0)
        return Motion(VehicleState(x, y, psi, u, r), t, length, reached, xy[:done + 1],
                      times[:done + 1])

    def track_python(self, s: VehicleState, t: float, length: float, u_ref: float,
                     r_ref: float, n: int, at_goal: AtGoal | None = None) -> Motion:
        """`track` in Python (the reference). Locals, not attributes, in the loop: it
        runs ten times a planner step."""
        tracker, dyn, dt, current = self.tracker, self.dyn, self.dt, self.current
        g = self.goal
        gx, gy, tol = g.x, g.y, g.tolerance
        pts, times = [(s.x, s.y)], [t]
        reached = False
        for i in range(n):
            fx, tz = tracker(u_ref, r_ref, s.u, s.r, dt)
            nxt = integrate(s, fx, tz, dyn, dt)
            if current is not None:  # (u, r) are relative to the water: drift with it
                cx, cy = current_at(current, s.x, s.y)
                nxt = dataclasses.replace(nxt, x=nxt.x + cx * dt, y=nxt.y + cy * dt)
            length += math.hypot(nxt.x - s.x, nxt.y - s.y)
            s = nxt
            t += dt
            pts.append((s.x, s.y))
            times.append(t)
            if (math.hypot(s.x - gx, s.y - gy) <= tol if at_goal is None
                    else at_goal(s.x, s.y, i + 1)):
                reached = True
                break
        return Motion(s, t, length, reached, np.asarray(pts), np.asarray(times))

    def follow_path(self, s: VehicleState, t: float, length: float, path: np.ndarray,
                    speed: float, n: int) -> Motion:
        """Kinematic path following for geometric planners: along `path` (m, 2) at
        `speed` for n sim steps, every vertex passed recorded so the clearance is that
        of the path itself."""
        path = np.asarray(path, float)
        seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        g = self.goal
        pts, times = [(s.x, s.y)], [t]
        t0, done = t, 0.0
        for _ in range(n):
            nxt = min(done + max(speed, 0.0) * self.dt, cum[-1])
            for k in np.flatnonzero((cum > done) & (cum < nxt)):
                pts.append((path[k, 0], path[k, 1]))
                times.append(t0 + cum[k] / speed)
            k = min(int(np.searchsorted(cum, nxt, side="right")) - 1, len(seg) - 1)
            if k >= 0:
                frac = (nxt - cum[k]) / seg[k] if seg[k] > 0 else 0.0
                x, y = path[k] + frac * (path[k + 1] - path[k])
                psi = math.atan2(path[k + 1, 1] - path[k, 1], path[k + 1, 0] - path[k, 0])
            else:
                x, y, psi = s.x, s.y, s.psi
            moving = nxt > done
            length += nxt - done
            done = nxt
            t += self.dt
            s = VehicleState(float(x), float(y), psi if moving else s.psi,
                             speed if moving else 0.0, 0.0)
            pts.append((s.x, s.y))
            times.append(t)
            if math.hypot(s.x - g.x, s.y - g.y) <= g.tolerance:
                return Motion(s, t, length, True, np.asarray(pts), np.asarray(times))
        return Motion(s, t, length, False, np.asarray(pts), np.asarray(times))
