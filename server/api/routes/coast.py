"""POST /api/scenarios/coast: a real coastline (GSHHG shorelines) as a scenario file.

The library call (`planner.worlds.coast.import_coast`) loads a land mask of 1.1 GB once
per process (about 10 s) and samples it; it runs in the coast lane's worker process
(server/jobs/coastwork.py), never in the server: at most `MAX_CONCURRENT` imports are
computed or waiting (one more is 503 with Retry-After), a request answers 504 after
`TIMEOUT_S` seconds and its worker is killed, and a worker idle for `IDLE_S` is retired
with its mask.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
from typing import Annotated, Literal, NoReturn

import anyio
from fastapi import APIRouter, Body, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from planner.contract.scenario import Scenario
from server.api.bodies import CHECKED
from server.api.deps import SettingsDep
from server.api.middleware import CheckedRoute
from server.api.problems import FieldError, ProblemError, responses
from server.jobs.lane import Busy, WorkLane

router = APIRouter(prefix="/api/scenarios", tags=["scenarios"], responses=responses(422),
                   route_class=CheckedRoute)

TIMEOUT_S = 60.0  # wall time of one request, including the first load of the mask

EXAMPLE = {"bbox": [15.0, 43.5, 15.7, 44.1], "size": 100.0, "resolution": 0.5,
           "sensing": "local"}

# Numbers are strict, as in the scenario file: "100" and true are refused, not coerced.
Metres = Annotated[float, Field(ge=0, le=1e5, strict=True)]
XY = tuple[Metres, Metres]
Lon = Annotated[float, Field(ge=-180, le=180, strict=True)]
Lat = Annotated[float, Field(ge=-90, le=90, strict=True)]


class CoastCreate(BaseModel):
    """What `auv-sandbox import-coast` takes, as JSON."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [EXAMPLE]})

    bbox: tuple[Lon, Lat, Lon, Lat] = Field(description="[west, south, east, north] in "
                                            "degrees.")
    size: float = Field(100.0, gt=0, le=1e5, strict=True, description="Side of the square "
                        "map, m.")
    resolution: float = Field(0.5, gt=0, le=1e4, strict=True, description="Field grid cell, m.")
    cell: float | None = Field(None, gt=0, le=1e4, strict=True,
                               description="Land raster cell, m (default 2 x resolution).")
    start: XY | None = Field(None, description="[x, y] in metres (default: picked).")
    goal: XY | None = Field(None, description="[x, y] in metres (default: picked).")
    clearance: float = Field(2.0, ge=0, le=1e4, strict=True, description="Picked start and "
                             "goal lie this far from land, joined by water that keeps it, m.")
    sensing: Literal["local", "global"] = "local"
    name: str = Field("coast", min_length=1, max_length=100)


def _size_errors(body: CoastCreate, settings) -> list[FieldError]:
    """The server's limits, checked before the mask is touched."""
    errs = []
    nodes = (round(body.size / body.resolution) + 1) ** 2
    if nodes > settings.max_grid_cells:
        errs.append(FieldError(field="resolution", message=(
            f"a {body.size:g} m map at {body.resolution:g} m has {nodes} grid nodes, more "
            f"than the limit {settings.max_grid_cells} (AUV_MAX_GRID_CELLS)")))
    cell = body.cell or 2 * body.resolution
    cells = max(1, round(body.size / cell)) ** 2
    if cells > settings.max_vertices:
        errs.append(FieldError(field="cell", message=(
            f"{cells} raster cells, more than the limit {settings.max_vertices} "
            "(AUV_MAX_VERTICES); use larger cells or a smaller map")))
    return errs


def coast_lane(request: Request) -> WorkLane:
    return request.app.state.coast_lane


@router.post("/coast", response_model=Scenario, responses=responses(400, 413, 422, 503, 504),
             summary="A real coastline in a longitude/latitude box, as a scenario file")
async def import_coast(body: Annotated[CoastCreate, Body(examples=[EXAMPLE]), CHECKED],
                       settings: SettingsDep, request: Request):
    """GSHHG full-resolution shorelines sampled onto a square map (planner.worlds.coast).
    422 names the field at fault (a box with no water or no connected open-water pair is
    `bbox`); 503 when the server lacks the optional `roaring-landmask` package, or
    MAX_CONCURRENT imports are under way."""
    from planner.worlds.coast import BBox, CoastError, CoastExtraMissing, check_sizes

    try:  # the library's own checks first, so that its message names the field
        BBox.parse(list(body.bbox))
        check_sizes(body.size, body.resolution, body.cell)
    except CoastError as exc:
        raise ProblemError(422, str(exc), [FieldError(field=exc.field, message=exc.message)]) \
            from None
    errors = _size_errors(body, settings)
    if errors:
        raise ProblemError(422, f"{errors[0].field}: {errors[0].message}", errors)
    try:
        import roaring_landmask  # noqa: F401  (the module only; its mask loads in the worker)
    except ImportError:
        missing(CoastExtraMissing().message)
    payload = dict(bbox=list(body.bbox), size=body.size, resolution=body.resolution,
                   start=body.start, goal=body.goal, sensing=body.sensing, cell=body.cell,
                   name=body.name, clearance=body.clearance)
    lane = coast_lane(request)
    try:
        # in a thread: the first call spawns the lane's process
        future = await anyio.to_thread.run_sync(lane.submit, payload)
    except Busy:
        msg = (f"{lane.concurrency} coast imports are under way; retry in a few seconds")
        raise ProblemError(503, msg, [FieldError(field="(server)", message=msg)],
                           headers={"Retry-After": "5"}) from None
    try:
        out = await asyncio.wait_for(asyncio.wrap_future(future), timeout=TIMEOUT_S)
    except TimeoutError:
        lane.abort()  # the import cannot be told to stop: its process (and mask) goes
        raise ProblemError(504, f"the coast import took longer than {TIMEOUT_S:g} s; retry",
                           ["(request): timed out"]) from None
    except (cf.process.BrokenProcessPool, cf.CancelledError) as exc:
        msg = f"the worker importing the coast was lost ({type(exc).__name__}); retry"
        raise ProblemError(503, msg, [FieldError(field="(server)", message=msg)],
                           headers={"Retry-After": "5"}) from None
    if "missing" in out:
        missing(out["missing"])
    if "error" in out:
        field, message = out["error"]
        raise ProblemError(422, f"{field}: {message}", [FieldError(field=field,
                                                                   message=message)])
    return JSONResponse(out["scenario"])  # made by the library's model: not validated again


def missing(message: str) -> NoReturn:
    raise ProblemError(503, message, [FieldError(field="(server)", message=message)],
                       type_="coast-extra-missing")
