"""The work behind POST /api/scenarios/coast, in its own worker process.

The library call (`planner.worlds.coast.import_coast`) loads the GSHHG land mask once
per process (about 10 s of CPU and 1.1 GB) and samples it. Loaded in the server, it held
the event loop for seconds and stayed resident; here it is loaded in the coast lane's
one process (server/jobs/lane.py), which is killed when a request times out and retired
after IDLE_S without an import, taking the mask with it.
"""

from __future__ import annotations

from typing import Any

from server.jobs.lane import WorkLane

IDLE_S = 300.0  # a worker with the mask loaded is kept this long for the next import
WORKERS = 1
MAX_CONCURRENT = 2  # imports computed or waiting at once; one more gets 503


def import_payload(payload: dict[str, Any]) -> dict[str, Any]:
    """`import_coast(**payload)` as plain data: {"scenario": {...}} or {"error": [field,
    message]} or {"missing": message} (the optional package is not installed)."""
    from planner.worlds.coast import CoastError, CoastExtraMissing, import_coast

    try:
        sc = import_coast(**payload)
    except CoastExtraMissing as exc:
        return {"missing": exc.message}
    except CoastError as exc:
        return {"error": [exc.field, exc.message]}
    return {"scenario": sc.model_dump(mode="json")}


def coast_lane(fn=import_payload) -> WorkLane:
    return WorkLane(fn, WORKERS, MAX_CONCURRENT, idle_s=IDLE_S)
