"""A class's board over REST: its summary and its students' finished runs, as JSON or
CSV (for export). Classes exist while `auv-sandbox serve` runs (server/session/classroom.py;
the live view puts its `Classroom` in `app.state.classroom`)."""

from __future__ import annotations

import csv
import io
import json
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field

from server.api.middleware import CheckedRoute
from server.api.problems import FieldError, ProblemError, responses
from server.session.classroom import ROW_FIELDS, ClassError, Classroom

router = APIRouter(prefix="/api/classes", tags=["classes"], responses=responses(404, 422),
                   route_class=CheckedRoute)

Code = Annotated[str, Path(min_length=1, max_length=20, pattern=r"^[A-Za-z0-9]+$",
                           description="The class code (as in the students' link).")]


class ClassRun(BaseModel):
    seq: int = Field(description="Order of arrival on the board (1, 2, ...).")
    student: str
    planner: str
    params: dict[str, Any] = Field(description="Parameters changed from the planner's "
                                   "defaults.")
    status: str = Field(description="reached, collided, timeout, stalled or error.")
    min_clearance: float | None = Field(description="Smallest distance to an obstacle, m.")
    travel_time: float | None = Field(description="Simulated time of the run, s.")
    path_length: float | None = Field(description="m.")
    world: str
    edited: bool = Field(description="The world was edited while the run went.")
    finished_at: str = Field(description="UTC, ISO 8601.")


class ClassRuns(BaseModel):
    code: str
    students: list[str]
    last_seq: int = Field(description="Pass it as `since` to get only newer rows.")
    runs: list[ClassRun]


def _classroom(request: Request) -> Classroom:
    room = getattr(request.app.state, "classroom", None)
    if room is None:
        msg = "classes need the live view: start the server with `auv-sandbox serve`"
        raise ProblemError(503, msg, [FieldError(field="(server)", message=msg)])
    return room


def _rows(request: Request, code: str, since: int) -> tuple[dict[str, Any], list[dict]]:
    room = _classroom(request)
    try:
        return room.summary(code), room.runs(code, since)
    except ClassError as exc:
        raise ProblemError(404, str(exc), [str(exc)]) from None


def runs_csv(rows: list[dict[str, Any]]) -> str:
    """The board as CSV, one row per run; `params` as a JSON object."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(ROW_FIELDS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (json.dumps(r[k], sort_keys=True) if k == "params" else
                        "" if r[k] is None else r[k]) for k in ROW_FIELDS})
    return buf.getvalue()


@router.get("/{code}/runs", response_model=ClassRuns,
            responses={200: {"content": {"text/csv": {}}, "description": "The runs as "
                             "JSON, or with format=csv as CSV."}, **responses(404, 503)},
            summary="A class's finished runs (the board), as JSON or CSV")
def class_runs(
    request: Request, code: Code,
    since: Annotated[int, Query(ge=0, le=10**9, description="Only rows with seq > since.")
                     ] = 0,
    format: Annotated[Literal["json", "csv"] | None, Query(
        description="json or csv (default: from the Accept header, else json)")] = None,
):
    summary, rows = _rows(request, code, since)
    if format == "csv" or (format is None and "text/csv" in request.headers.get("accept", "")):
        return Response(runs_csv(rows), media_type="text/csv; charset=utf-8", headers={
            "Content-Disposition": f'attachment; filename="class-{summary["code"]}.csv"'})
    last = max([summary["last_seq"]] + [r["seq"] for r in rows])
    body = ClassRuns(code=summary["code"], students=summary["students"], last_seq=last,
                     runs=[ClassRun(**r) for r in rows])
    return JSONResponse(body.model_dump(mode="json"))
