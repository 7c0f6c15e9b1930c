"""The MPC's field state: T_C and h of the known map and the tracked movers, rebuilt
when the known map's version or the tracked set changes (method page sections 2 and 6).

`MPCFields` owns everything that lasts from step to step (the incremental marches, the
movers' cached terms, the trackers' estimates, the band d_clip of every rebuild); the
evaluators (planner/planners/mpc_eval.py) read only a `StepFields` view of one step.
How h is built is the planner's: `MPCFields` calls the `build_barrier(known)` and
`build_moving_terms(tracks, d_clip)` it is given (FMM for MPC-FMCBF, an APF or circles
for the comparison planners).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from planner.fields.arrival_time import ArrivalTime, arrival_time, goal_phi
from planner.fields.barrier import BarrierField, fmm_static_barrier
from planner.fields.incremental import IncrementalBarrier
from planner.fields.incremental_tc import IncrementalArrival
from planner.planners.base import Observation, WorldSpec
from planner.sensing.sonar import KnownMap
from planner.world.grid import seed_phi


class StepFields(NamedTuple):  # a tuple: built every step, cheaply
    """What one step's evaluation reads: T_C, h (with its moving terms) and the movers'
    k_sigma inflation at the step's time (None when nothing is inflated)."""

    arrival: ArrivalTime
    barrier: BarrierField
    margins: np.ndarray | None


class MPCFields:
    """T_C and h for the MPC, kept current with the known map and the tracks."""

    def __init__(self, world: WorldSpec, build_barrier: Callable[[KnownMap], BarrierField],
                 build_moving_terms: Callable[[list, float], list],
                 mover_cache: dict | None = None):
        self.world = world
        self.grid = world.grid
        self._build_barrier = build_barrier
        self._build_moving_terms = build_moving_terms
        self.phi_goal, _ = goal_phi(self.grid, world.goal)
        self.version: int | None = None  # the known map's version the fields are of
        self._tracks: tuple[tuple[int, int], ...] = ()
        self._tracks_d_clip: float | None = None  # the band the moving terms were built for
        self.estimates: list = []  # per moving term: its tracking.Estimate, or None
        self.mover_cache: dict = {} if mover_cache is None else mover_cache
        self.arrival: ArrivalTime | None = None
        self.barrier: BarrierField | None = None
        self.incremental: IncrementalBarrier | None = None
        self.incremental_tc: IncrementalArrival | None = None
        self.changes = 0  # bumped whenever a field changes (solver rebuilds key on it)
        self.d_clips: list[float] = []  # the barrier band of every field rebuild (stats)

    def fmm_barrier(self, known: KnownMap, params: Any) -> BarrierField:
        """The static FMM barrier of the known obstacles (method page section 2),
        re-marched near the new nodes (`incremental_fields`) or from scratch."""
        if params.incremental_fields:
            if self.incremental is None:
                self.incremental = IncrementalBarrier(self.grid, params.alpha_clip,
                                                      params.d_clip)
            return self.incremental.update(known.occ, known.raster.sd)
        phi = seed_phi(known.occ, known.raster.sd, self.grid.res)
        return fmm_static_barrier(phi, self.grid, params.alpha_clip, params.d_clip)

    def update(self, obs: Observation, params: Any, resume: bool = True) -> bool:
        """Recompute fields if the known map or the tracked obstacles changed; a lazy T_C
        is then made final where this step reads it (`resume=False`: not, for a look
        that must leave the run as it is). True when a field changed."""
        changed = False
        if obs.known.version != self.version or self.arrival is None:
            if params.incremental_fields:
                if self.incremental_tc is None:
                    self.incremental_tc = IncrementalArrival(
                        self.grid, self.world.goal, self.phi_goal, params.fmm_order,
                        lazy=params.lazy_arrival())
                self.arrival = self.incremental_tc.update(
                    obs.known.occ, reach(obs, params) if self.incremental_tc.lazy else None)
            else:
                self.arrival = arrival_time(obs.known.occ, self.grid, self.world.goal,
                                            self.phi_goal, params.fmm_order)
            movers = self.barrier.movers if self.barrier is not None else []
            self.barrier = self._build_barrier(obs.known)
            self.barrier.movers = movers
            self.d_clips.append(float(self.barrier.d_clip))
            self.version = obs.known.version
            changed = True
        if resume and self.incremental_tc is not None and self.incremental_tc.lazy:
            self.arrival = self.incremental_tc.ensure(*reach(obs, params))  # final near
        ids = tuple((m.index, m.estimate.version if m.estimate else 0) for m in obs.tracks)
        if ids != self._tracks or self.barrier.d_clip != self._tracks_d_clip:
            # a track or estimate changed, or the band d_clip did (a scan can change it)
            if any(m.estimate for m in obs.tracks):
                self.mover_cache.clear()  # an estimate moved: its cached march is stale
            self.barrier.movers = self._build_moving_terms(obs.tracks, self.barrier.d_clip)
            self._tracks = ids
            self._tracks_d_clip = self.barrier.d_clip
            changed = True
        self.estimates = [m.estimate for m in obs.tracks]  # the trackers' covariances now
        if changed:
            self.changes += 1
        return changed

    def mover_margins(self, t: float, params: Any) -> np.ndarray | None:
        """The k_sigma inflation of each moving term at each predicted step, in units of
        h: mu[j, i] = min((k_sigma sigma_j(t + i dt) + b_j) / d_clip, 0.9), with sigma_j
        the largest standard deviation of track j's predicted position from the filter's
        current covariance and b_j how far its published outline may be from the current
        estimate (`Estimate.bias`; 0 for movers whose velocity is given). A term's h
        becomes (h - mu) / (1 - mu): its zero level moves out by k_sigma sigma + b and
        h = 1 stays 1. None when nothing is inflated."""
        p = params
        if p.k_sigma <= 0 or not any(e is not None for e in self.estimates):
            return None
        ahead = t + p.dt * np.arange(p.horizon + 1)  # the predicted steps' real times
        mu = np.zeros((len(self.estimates), p.horizon + 1))
        for j, est in enumerate(self.estimates):
            if est is not None:
                tau = ahead - est.t
                mu[j] = np.minimum((p.k_sigma * est.position_sigma(tau) + est.bias(tau))
                                   / self.barrier.d_clip, 0.9)
        return mu

    def at(self, t: float, params: Any, arrival: ArrivalTime | None = None) -> StepFields:
        """The fields a step at time t reads (`arrival`: another T_C map, e.g. a lazy
        one completed on a copy, for a look that must not advance the run's)."""
        return StepFields(self.arrival if arrival is None else arrival, self.barrier,
                          self.mover_margins(t, params))

    def stats(self) -> dict:
        """The barrier band d_clip (m) over the run's field rebuilds: first, last, min,
        max (it shrinks as the sonar reveals the map), and the rebuild count."""
        d = self.d_clips
        if not d:
            return {"field_rebuilds": 0}
        return {"field_rebuilds": len(d), "d_clip": {
            "first": round(d[0], 4), "last": round(d[-1], 4),
            "min": round(min(d), 4), "max": round(max(d), 4)}}


def reach(obs: Observation, params: Any) -> tuple[float, float, float]:
    """(x, y, the farthest a rollout goes this step: u_max and the current predicted,
    over the horizon): where the step reads T_C (the lazy re-march's read set)."""
    p = params
    cx, cy = obs.current if p.current_aware else (0.0, 0.0)
    return obs.x, obs.y, (p.u_max + math.hypot(cx, cy)) * p.horizon * p.dt
