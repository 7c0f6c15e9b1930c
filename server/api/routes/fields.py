"""GET/POST /api/fields: the arrival-time and barrier fields of a scenario, as arrays or
as a PNG picture. The work runs in the fields' lane of processes (server/jobs/fieldwork.py):
never on the event loop, at most AUV_FIELDS_CONCURRENCY at once, 503 with Retry-After
beyond."""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
from typing import Annotated, Literal

import anyio
from fastapi import APIRouter, Body, Query, Request
from fastapi.responses import Response

from planner.contract.scenario import Scenario
from server.api.bodies import CHECKED
from server.api.bundled import UnknownScenario, bundled
from server.api.deps import SettingsDep
from server.api.middleware import CheckedRoute
from server.api.models import FieldsPublic, FieldsRequest
from server.api.problems import FieldError, ProblemError, responses
from server.api.validation import Checks
from server.jobs.lane import Busy, WorkLane

router = APIRouter(prefix="/api/fields", tags=["fields"], responses=responses(422),
                   route_class=CheckedRoute)

Format = Literal["json", "png"]
FieldName = Literal["arrival_time", "barrier", "known"]
_PNG = {200: {"content": {"image/png": {}},
              "description": "The fields as JSON, or with format=png one field as a PNG."}}


def fields_pool(request: Request) -> WorkLane:
    return request.app.state.fields_pool


async def _answer(request: Request, sc: Scenario, settings, checks, prefix: str,
                  t: float | None, fmt: Format, which: FieldName) -> Response:
    checks.require(sc, prefix, purpose="fields")
    png = fmt == "png" or "image/png" in request.headers.get("accept", "").split(",")[0]
    payload = {"scenario": sc.model_dump(mode="json"), "t": t, "png": png, "field": which}
    try:
        # in a thread: the first call spawns the lane's process (a fork of this one)
        future = await anyio.to_thread.run_sync(fields_pool(request).submit, payload)
    except Busy:
        msg = (f"{settings.fields_concurrency} field requests are being computed "
               "(AUV_FIELDS_CONCURRENCY); retry in a few seconds")
        raise ProblemError(503, msg, [FieldError(field="(server)", message=msg)],
                           headers={"Retry-After": "2"}) from None
    try:
        media, body = await asyncio.wait_for(asyncio.wrap_future(future),
                                             timeout=settings.fields_timeout_s)
    except TimeoutError:
        msg = (f"the fields took longer than {settings.fields_timeout_s:g} s "
               "(AUV_FIELDS_TIMEOUT_S); use a coarser resolution")
        raise ProblemError(504, msg, [FieldError(field="(server)", message=msg)]) from None
    except (cf.process.BrokenProcessPool, cf.CancelledError) as exc:
        msg = f"the worker computing the fields was lost ({type(exc).__name__}); retry"
        raise ProblemError(503, msg, [FieldError(field="(server)", message=msg)],
                           headers={"Retry-After": "2"}) from None
    except (ValueError, ArithmeticError) as exc:  # e.g. a degenerate map (see docs/api.md)
        msg = f"the fields cannot be computed for this scenario: {type(exc).__name__}: {exc}"
        field = prefix or "(scenario)"
        raise ProblemError(422, msg, [FieldError(field=field, message=msg)]) from None
    return Response(body, media_type=media)


@router.get("", response_model=FieldsPublic,
            responses={**_PNG, **responses(404, 413, 422, 503, 504)},
            summary="Fields of a bundled scenario")
async def get_fields(
    request: Request, settings: SettingsDep, checks: Checks,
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
    return await _answer(request, sc, settings, checks, "scenario", t, format, field)


@router.post("", response_model=FieldsPublic,
             responses={**_PNG, **responses(400, 413, 422, 503, 504)},
             summary="Fields of a scenario sent in the body")
async def post_fields(
    request: Request, settings: SettingsDep, checks: Checks,
    body: Annotated[FieldsRequest, Body(), CHECKED],
    format: Annotated[Format, Query(description="json (arrays) or png (a picture)")] = "json",
    field: Annotated[FieldName, Query(description="Which field the PNG shows.")] = "barrier",
):
    return await _answer(request, body.scenario, settings, checks, "scenario", body.t,
                         format, field)
