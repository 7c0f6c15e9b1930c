"""GET/POST /api/fields: the arrival-time and barrier fields of a scenario, as arrays or
as a PNG picture."""

from __future__ import annotations

import io
import math
from typing import Annotated, Any, Literal

import anyio
import numpy as np
from fastapi import APIRouter, Body, Query, Request
from fastapi.responses import Response

from planner.planners.base import ParamError
from planner.scenario import Scenario
from server.bundled import UnknownScenario, bundled
from server.deps import SettingsDep
from server.limits import check_planner, grid_cells, param_error, size_errors
from server.middleware import CheckedRoute
from server.models import ArrayPublic, FieldsPublic, FieldsRequest, GridPublic
from server.problems import FieldError, ProblemError, responses
from server.worker import field_arrays

router = APIRouter(prefix="/api/fields", tags=["fields"], responses=responses(422),
                   route_class=CheckedRoute)

Format = Literal["json", "png"]
FieldName = Literal["arrival_time", "barrier", "known"]
_PNG = {200: {"content": {"image/png": {}},
              "description": "The fields as JSON, or with format=png one field as a PNG."}}


def _array(a: np.ndarray) -> ArrayPublic:
    a = np.asarray(a, dtype=float)
    values = [[v if math.isfinite(v) else None for v in row] for row in a.round(6).tolist()]
    return ArrayPublic(shape=list(a.shape), values=values)


def _png(name: str, scenario: Scenario, f: dict[str, Any], which: FieldName) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    g = f["grid"]
    values = np.asarray(f[which], dtype=float)
    ny, nx = values.shape
    extent = (g.x0 - g.res / 2, g.x0 + (nx - 0.5) * g.res,
              g.y0 - g.res / 2, g.y0 + (ny - 0.5) * g.res)
    fig = Figure(figsize=(6.4, 5.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    shown = np.ma.masked_invalid(values)
    cmap = {"arrival_time": "viridis", "barrier": "magma", "known": "Greys"}[which]
    im = ax.imshow(shown, origin="lower", extent=extent, cmap=cmap, interpolation="nearest")
    fig.colorbar(im, ax=ax, label={"arrival_time": "arrival time T (m)",
                                   "barrier": "barrier h", "known": "known obstacle"}[which])
    ax.plot([scenario.start.x], [scenario.start.y], "o", color="white", mec="black")
    ax.plot([scenario.goal.x], [scenario.goal.y], "*", color="gold", mec="black", ms=12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{name}: {which} at t = {f['t']:g} s")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


async def _answer(request: Request, sc: Scenario, settings, t: float | None, fmt: Format,
                  which: FieldName):
    cells = grid_cells(sc)
    if cells > settings.fields_max_grid_cells:
        msg = (f"{cells} grid nodes, more than the limit {settings.fields_max_grid_cells} "
               "(AUV_FIELDS_MAX_GRID_CELLS); use a coarser resolution")
        raise ProblemError(413, f"map.resolution: {msg}",
                           [FieldError(field="map.resolution", message=msg)])
    # no run here: simulated time does not matter, only the size of the world
    errors = [e for e in size_errors(sc, settings, max_cells=settings.fields_max_grid_cells)
              if not e.field.startswith("simulation.")]
    if errors:
        raise ProblemError(422, f"{errors[0].field}: {errors[0].message}", errors)
    try:
        check_planner(sc.planner.name, dict(sc.planner.params))
    except ParamError as exc:
        fe = param_error(exc)
        raise ProblemError(422, f"{fe.field}: {fe.message}", [fe]) from None
    payload = {"scenario": sc.model_dump(mode="json"), "t": t}
    # FMM is C code: a worker thread keeps the event loop free while it runs.
    try:
        f = await anyio.to_thread.run_sync(field_arrays, payload)
    except (ValueError, ArithmeticError) as exc:  # e.g. a degenerate map (see docs/api.md)
        msg = f"the fields cannot be computed for this scenario: {type(exc).__name__}: {exc}"
        raise ProblemError(422, msg, [FieldError(field="(scenario)", message=msg)]) from None
    if fmt == "png" or "image/png" in request.headers.get("accept", "").split(",")[0]:
        png = await anyio.to_thread.run_sync(_png, sc.name, sc, f, which)
        return Response(png, media_type="image/png")
    g = f["grid"]
    return FieldsPublic(
        scenario=sc.name, t=float(f["t"]), d_clip=float(f["d_clip"]),
        grid=GridPublic(x0=g.x0, y0=g.y0, resolution=g.res, shape=list(g.shape)),
        arrival_time=_array(f["arrival_time"]), barrier=_array(f["barrier"]),
        known=_array(f["known"]))


@router.get("", response_model=FieldsPublic, responses={**_PNG, **responses(404, 413, 422)},
            summary="Fields of a bundled scenario")
async def get_fields(
    request: Request, settings: SettingsDep,
    scenario: Annotated[str, Query(max_length=200, description="A bundled scenario name.")],
    t: Annotated[float | None, Query(ge=0, le=1e6, description="Time in s (moving "
                                     "obstacles); default 0.")] = None,
    format: Annotated[Format, Query(description="json (arrays) or png (a picture)")] = "json",
    field: Annotated[FieldName, Query(description="Which field the PNG shows.")] = "barrier",
):
    try:
        sc = bundled(scenario)
    except UnknownScenario as exc:
        raise ProblemError(404, str(exc), [FieldError(field="scenario", message=str(exc))]) \
            from None
    return await _answer(request, sc, settings, t, format, field)


@router.post("", response_model=FieldsPublic, responses={**_PNG, **responses(400, 413, 422)},
             summary="Fields of a scenario sent in the body")
async def post_fields(
    request: Request, settings: SettingsDep, body: Annotated[FieldsRequest, Body()],
    format: Annotated[Format, Query(description="json (arrays) or png (a picture)")] = "json",
    field: Annotated[FieldName, Query(description="Which field the PNG shows.")] = "barrier",
):
    return await _answer(request, body.scenario, settings, body.t, format, field)
