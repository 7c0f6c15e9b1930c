"""One planner's run inside a live session, and what the view reads of it.

`Run` wraps a `Simulation` with the live plot's history, the count of infeasible steps
and whether the world was edited while it went; `readouts`, `candidates` and
`Run.frame()` read it (the session calls them under its lock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.planners.base import ParamError
from planner.sim.simulation import Simulation, StepRecord
from server.session.frame import RunFrame
from server.session.sensing_frame import SensingRecorder

MAX_HISTORY = 4000  # points kept per run for the live plot; older ones are thinned


@dataclass
class Run:
    """One planner's run on the session's world, with what the live plot needs."""

    planner: str
    sim: Simulation
    last: StepRecord | None = None
    hist: tuple[list[float], ...] = field(default_factory=lambda: ([], [], [], []))
    infeasible_steps: int = 0
    edited: bool = False  # the world changed while this run was going
    error: str | None = None  # an exception raised by the planner stops this run
    sensing: SensingRecorder = field(default_factory=SensingRecorder)
    _row: tuple[tuple, dict[str, Any]] | None = field(default=None, repr=False,
                                                      compare=False)

    @property
    def status(self) -> str:
        return "error" if self.error else self.sim.status

    @property
    def over(self) -> bool:
        return self.sim.done or self.error is not None

    def record(self, rec: StepRecord) -> None:
        self.last = rec
        if rec.decision.fallback is not None:
            self.infeasible_steps += 1
        h = rec.decision.h
        for lst, v in zip(self.hist, (rec.t, rec.u, float(h) if math.isfinite(h) else
                                      float("nan"), float(rec.clearance)), strict=True):
            lst.append(v)
        if len(self.hist[0]) > MAX_HISTORY:
            for lst in self.hist:
                del lst[1::2]

    def table_row(self) -> dict[str, Any]:
        """The compare table's row; kept until the run steps or changes (every frame
        asks, and its metrics summarise every step so far)."""
        key = (id(self.sim), self.sim.k, self.status, self.edited, self.infeasible_steps)
        if self._row is None or self._row[0] != key:
            self._row = (key, self._table_row())
        return dict(self._row[1])

    def _table_row(self) -> dict[str, Any]:
        sim = self.sim
        row: dict[str, Any] = {"planner": self.planner, "status": self.status, "t": sim.t,
                               "path_length": sim.path_length,
                               "min_clearance": sim.min_clearance,
                               "infeasible_steps": self.infeasible_steps, "steps": sim.k,
                               "edited": self.edited}
        if sim.k > 0:
            m = sim.result().metrics.to_dict()
            row.update({k: m[k] for k in ("path_length", "min_clearance", "travel_time",
                                          "step_time_ms") if k in m})
        return row

    def frame(self) -> RunFrame:
        s, tr = self.sim.state, self.sim.trajectory
        pred = self.last.decision.predicted if self.last is not None else None
        depth = getattr(self.sim, "depth_state", None)  # a 3D run (Simulation3D)
        three = {} if depth is None else {
            "z": float(depth.z), "trail_z": np.array(tr.z),
            "predicted_z": None if pred is None else np.array(pred[:, 3])}
        return RunFrame(self.planner, s.x, s.y, s.psi, s.u, self.sim.t, self.sim.k,
                        self.status, None if pred is None else np.array(pred[:, :2]),
                        np.column_stack([tr.x, tr.y]), self.edited, self.error,
                        self.sensing.frame(self.sim), **three)


def readouts(run: Run, goal) -> dict[str, Any]:
    """Live numbers of a run."""
    sim, s = run.sim, run.sim.state
    d = run.last.decision if run.last else None
    depth = getattr(sim, "depth_state", None)  # a 3D run: its height and 3D distance
    three = {} if depth is None else {"z": float(depth.z), "w": float(depth.w)}
    return {
        **three,
        "t": sim.t, "speed": s.u, "distance_to_goal": math.hypot(s.x - goal.x, s.y - goal.y)
        if depth is None else sim.distance_to_goal(),
        "h": d.h if d else float("nan"), "t_c": d.t_c if d else float("nan"),
        "min_clearance": sim.min_clearance,
        "solver_status": d.solver_status if d else "-",
        "fallback": d.fallback if d else None,
        "step_ms": run.last.planner_ms if run.last else float("nan"),
        "status": run.status, "planner": run.planner, "k": sim.k,
        "infeasible_steps": run.infeasible_steps, "error": run.error,
    }


def candidates(sim: Simulation) -> dict[str, Any]:
    """Every candidate rollout the run's planner weighs at the current state, with whether
    it meets the barrier (CBF) and no-reversing constraints; the run is not advanced.
    ParamError for planners that sample no candidates."""
    pl = sim.planner
    if not hasattr(pl, "inspect"):
        raise ParamError(f"{sim.planner_name} does not sample candidate rollouts; "
                         "choose an MPC planner for this view")
    # the run's own planner, fields and input (estimated movers, the current): what its
    # next step will weigh, no new fast march
    dec = pl.inspect(sim.observation())
    c = dec.candidates or {}
    return {"x": np.asarray(c.get("x", [])), "y": np.asarray(c.get("y", [])),
            "cbf_ok": np.asarray(c.get("cbf_ok", []), bool),
            "no_reversing_ok": np.asarray(c.get("no_reversing_ok", []), bool),
            "chosen": c.get("chosen"), "u": c.get("u", []), "r": c.get("r", []),
            "cbf_margin": np.asarray(c.get("cbf_margin", []), float),
            "cost": c.get("cost", []), "t": sim.t, "k": sim.k, "h": dec.h,
            "u_cmd": dec.u, "r_cmd": dec.r}
