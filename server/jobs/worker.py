"""What a worker process (or a Dask worker) runs: one scenario, one planner, to the end.

Plain dicts in and out, so the same function runs in the local process pool and on a
Dask cluster and gives the same numbers; the run itself is planner/sim/run.py's
`run_to_end`, as for the command line.
"""

from __future__ import annotations

import json
import os
import traceback
from typing import Any

from planner.sim.run import RunTask, clean, run_to_end

__all__ = ["clean", "execute_run", "field_arrays", "run_payload_task"]


def run_payload_task(payload: dict[str, Any]) -> RunTask:
    """The library task of a REST run `{"scenario": {...}, "planner": str | None,
    "params": {...}}`. A job run is labelled by its parameter overrides, as a sweep's
    runs are (planner/sim/run.py `sweep`), so its row equals the CLI's."""
    params = dict(payload.get("params") or {})
    return RunTask(json.dumps(payload["scenario"]), payload.get("planner"), params,
                   labels=dict(params), keep_trajectory=True)


def execute_run(payload: dict[str, Any]) -> dict[str, Any]:
    """Run one REST run to the end with planner/sim/run.py's `run_to_end`.

    Returns {"metrics": <the row without its trajectory>, "trajectory": {...},
    "worker": "host:pid"} or {"error": "..."}; never raises, so a bad run cannot break
    the pool.
    """
    try:
        row = run_to_end(run_payload_task(payload))
        trajectory = row.pop("trajectory")
        return {"metrics": row, "trajectory": trajectory,
                "worker": f"{os.uname().nodename}:{os.getpid()}"}
    except Exception as exc:  # a failed run is a result, recorded with its reason
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return {"error": tb[:2000]}


def field_arrays(payload: dict[str, Any]) -> dict[str, Any]:
    """The arrival-time and barrier fields of a scenario at time t (see /api/fields)."""
    from planner.contract.scenario import parse_scenario
    from planner.sim.simulation import Simulation

    scenario = parse_scenario(payload["scenario"])
    sim = Simulation(scenario, payload.get("planner"), payload.get("params") or {})
    # what the vehicle knows at its first step (in local sensing: the first sonar scan)
    sim.sonar.scan(sim.state.x, sim.state.y, 0.0, force=True)
    snap = sim.field_snapshot(payload.get("t"))
    return {"grid": snap.grid, "arrival_time": snap.arrival_time, "barrier": snap.barrier,
            "known": snap.known, "d_clip": snap.d_clip, "t": snap.t}
