"""What a worker process (or a Dask worker) runs: one scenario, one planner, to the end.

Plain dicts in and out, so the same function runs in the local process pool and on a
Dask cluster and gives the same numbers.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from typing import Any


def clean(value: Any) -> Any:
    """JSON-safe copy: NaN and infinities become None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    return value


def execute_run(payload: dict[str, Any]) -> dict[str, Any]:
    """Run `payload = {"scenario": {...}, "planner": str, "params": {...}}`.

    Returns {"metrics": {...}, "trajectory": {...}} or {"error": "..."}; never raises, so
    a bad run cannot break the pool.
    """
    try:
        from planner.scenario import parse_scenario
        from planner.sim import Simulation

        scenario = parse_scenario(payload["scenario"])
        sim = Simulation(scenario, payload.get("planner"), payload.get("params") or {})
        result = sim.run()
        return {"metrics": clean(result.metrics.to_dict()),
                "trajectory": clean(result.trajectory.to_dict()),
                "worker": f"{os.uname().nodename}:{os.getpid()}"}
    except Exception as exc:  # a failed run is a result, recorded with its reason
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return {"error": tb[:2000]}


def field_arrays(payload: dict[str, Any]) -> dict[str, Any]:
    """The arrival-time and barrier fields of a scenario at time t (see /api/fields)."""
    from planner.scenario import parse_scenario
    from planner.sim import Simulation

    scenario = parse_scenario(payload["scenario"])
    sim = Simulation(scenario, payload.get("planner"), payload.get("params") or {})
    # what the vehicle knows at its first step (in local sensing: the first sonar scan)
    sim.sonar.scan(sim.state.x, sim.state.y, 0.0, force=True)
    snap = sim.field_snapshot(payload.get("t"))
    return {"grid": snap.grid, "arrival_time": snap.arrival_time, "barrier": snap.barrier,
            "known": snap.known, "d_clip": snap.d_clip, "t": snap.t}


def init_worker() -> None:
    """Pool initializer: import the library once and exit if the server dies (SIGKILL
    leaves no one to stop the pool)."""
    import planner.sim  # noqa: F401  (warm import: the first run is not slower)

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()
