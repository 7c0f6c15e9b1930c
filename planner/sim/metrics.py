"""Run metrics, named as in docs/scenario-format.md ("Results")."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np


class Simulation(Protocol):
    """What the metrics read of a run (planner.sim.simulation.Simulation, which imports this
    module: the metrics stay below the loop)."""

    records: Sequence[Any]  # planner.sim.simulation.StepRecord, one per planner step
    status: str
    min_clearance: float
    path_length: float
    t: float
    planner_name: str
    velocity_errors: Sequence[float]  # tracked movers' velocity errors, m/s


@dataclass
class Metrics:
    reached: bool
    collided: bool
    min_clearance: float | None  # None when the map has no obstacles
    path_length: float
    travel_time: float
    steps: int
    step_time_ms: dict[str, float]
    infeasible_steps: int
    planner: str
    # extensions
    status: str  # reached | collided | timeout | running
    fallback_steps: dict[str, int]
    field_updates: int
    wall_time_s: float | None
    realtime_factor: float | None
    field_update_ms: dict[str, float]  # median, p95, max over the steps that rebuilt fields
    mover_velocity_error: dict[str, float] | None = None  # m/s, tracked movers after 5 s

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Metrics3D(Metrics):
    """A 3D world's metrics: also the least distance (m) to the seabed or the surface
    alone (docs/scenario-format.md, "Depth")."""

    min_depth_clearance: float | None = None


def step_time_summary(ms: list[float]) -> dict[str, float]:
    if not ms:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    a = np.asarray(ms)
    return {
        "median": round(float(np.median(a)), 4),
        "p95": round(float(np.percentile(a, 95)), 4),
        "max": round(float(a.max()), 4),
    }


def _finite(v: float) -> float | None:
    return round(float(v), 4) if np.isfinite(v) else None


def summarise(sim: Simulation, wall_s: float | None = None) -> Metrics:
    """The run's metrics (`Metrics3D` for a 3D world's run, whose simulation has
    `min_depth_clearance`)."""
    recs = sim.records
    fallbacks: dict[str, int] = {}
    for r in recs:
        if r.decision.fallback:
            fallbacks[r.decision.fallback] = fallbacks.get(r.decision.fallback, 0) + 1
    collided = sim.status == "collided"
    depth = _depth_clearance(sim, collided)
    extra = {} if depth is None else {"min_depth_clearance": depth}
    return (Metrics if depth is None else Metrics3D)(
        reached=sim.status == "reached",
        collided=collided,
        min_clearance=0.0 if collided else _finite(sim.min_clearance),
        path_length=round(sim.path_length, 4),
        travel_time=round(sim.t, 4),
        steps=len(recs),
        step_time_ms=step_time_summary([r.planner_ms for r in recs]),
        infeasible_steps=sum(1 for r in recs if r.decision.fallback is not None),
        planner=sim.planner_name,
        status=sim.status,
        fallback_steps=fallbacks,
        field_updates=sum(1 for r in recs if r.decision.field_updated),
        wall_time_s=None if wall_s is None else round(wall_s, 4),
        realtime_factor=None if not wall_s else round(sim.t / wall_s, 2),
        field_update_ms=step_time_summary(
            [r.decision.field_ms for r in recs if r.decision.field_updated]),
        mover_velocity_error=_error_summary(sim.velocity_errors),
        **extra,
    )


def _depth_clearance(sim: Simulation, collided: bool) -> float | None:
    """A 3D world's smallest distance to the seabed or the surface (Simulation3D's
    `min_depth_clearance`; a 2D run has none)."""
    d = getattr(sim, "min_depth_clearance", None)
    return None if d is None else 0.0 if collided else _finite(d)


def _error_summary(errors: list[float]) -> dict[str, float] | None:
    """Median and max of the tracks' velocity errors (None without tracking)."""
    if not errors:
        return None
    a = np.asarray(errors)
    return {"median": float(f"{np.median(a):.3g}"), "max": float(f"{a.max():.3g}")}
