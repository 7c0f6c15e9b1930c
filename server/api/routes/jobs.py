"""Jobs: batches of runs (a sweep or a list), queued, run by the worker pool, persisted."""

from __future__ import annotations

import csv
import io
import json
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, Header, Path, Query, Request, Response
from fastapi.responses import JSONResponse

from server.api.bodies import CHECKED
from server.api.deps import RunnerDep, SettingsDep, StoreDep, require_token
from server.api.limits import work_errors
from server.api.middleware import CheckedRoute
from server.api.models import (
    JobCreate,
    JobLinks,
    JobPage,
    JobPublic,
    JobResults,
    JobStatus,
    Progress,
    RunDetail,
    RunPublic,
    when,
)
from server.api.openapi import SETTING_MAX
from server.api.problems import FieldError, ProblemError, responses
from server.jobs.runner import JobRunner
from server.jobs.spec import body_hash, expand
from server.jobs.store import TERMINAL, JobConflict, JobNotFound, Store
from server.settings import Settings

router = APIRouter(prefix="/api/jobs", tags=["jobs"], responses=responses(422),
                   route_class=CheckedRoute)

JobId = Annotated[str, Path(max_length=64, description="The id POST /api/jobs answered.")]
_CSV = {200: {"content": {"text/csv": {}},
              "description": "The runs' results as JSON, or with format=csv as CSV."}}


def _not_found(job_id: str) -> ProblemError:
    return ProblemError(404, f"no job '{job_id}'",
                        [FieldError(field="job_id", message=f"no job '{job_id}'")])


def _run(r: dict[str, Any]) -> RunPublic:
    return RunPublic(index=r["idx"], status=r["status"], planner=r["planner"],
                     params=r["params"], seed=r["seed"], attempts=r["attempts"],
                     error=r["error"], note=r["note"], metrics=r["metrics"],
                     started_at=when(r["started_at"]), finished_at=when(r["finished_at"]))


def job_public(job: dict[str, Any], store: Store | None = None) -> JobPublic:
    c = job["counts"]
    base = f"/api/jobs/{job['id']}"
    results = None
    if store is not None and job["status"] in TERMINAL:
        results = [_run(r) for r in store.runs(job["id"])]
    return JobPublic(
        id=job["id"], label=job["label"], status=job["status"],
        progress=Progress(done=c["succeeded"] + c["failed"] + c["cancelled"],
                          total=job["total"], **c),
        error=job["error"], created_at=when(job["created_at"]),
        started_at=when(job["started_at"]), finished_at=when(job["finished_at"]),
        links=JobLinks(self=base, results=f"{base}/results",
                       csv=f"{base}/results?format=csv"),
        results=results)


def submit_job(body: JobCreate, store: Store, runner: JobRunner, settings: Settings,
               idempotency_key: str | None = None) -> tuple[str, bool]:
    """Create a job from a parsed body (the job service, also called in-process by the
    live view): checks every run and the job's total work, stores it, wakes the runner.
    Returns (job id, created); raises ProblemError (409, 413, 422) naming the field."""
    specs = expand(body, settings)
    work = work_errors(specs, settings, "runs" if body.runs is not None else "scenario")
    if work:
        raise ProblemError(413, f"{work[0].field}: {work[0].message}", work,
                           type_="job-too-large")
    request = {"form": "runs" if body.runs is not None else "sweep",
               "planners": body.planners, "sweep": body.sweep, "seeds": body.seeds,
               "scenario": (body.scenario if isinstance(body.scenario, str) else
                            getattr(body.scenario, "name", None))}
    try:
        job_id, created = store.create_job(specs, request, body.label, idempotency_key,
                                           body_hash(body) if idempotency_key else None)
    except JobConflict as exc:
        msg = (f"Idempotency-Key '{idempotency_key}' was used for job {exc} with another body; "
               "use a new key for a new job")
        raise ProblemError(409, msg, [FieldError(field="header.idempotency-key",
                                                 message=msg)]) from None
    if created:
        runner.wake()
    return job_id, created


@router.post("", status_code=202, response_model=JobPublic,
             responses=responses(400, 401, 409, 413, 422),
             dependencies=[Depends(require_token)],
             summary="Submit a job: a sweep or a list of runs; answers 202 at once")
def create_job(
    body: Annotated[JobCreate, Body(), CHECKED], response: Response, store: StoreDep,
    runner: RunnerDep, settings: SettingsDep,
    idempotency_key: Annotated[str | None, Header(
        max_length=200, description="Retrying with the same key and body returns the same "
        "job; the same key with another body is a 409.")] = None,
) -> JobPublic:
    """Sweep: `{"scenario": {...} or "bundled-name", "planners": [...], "sweep": {"gamma":
    [...]}, "seeds": [...]}` (all but scenario optional). List: `{"runs": [scenario, ...]}`.
    With AUV_API_TOKEN set, send `Authorization: Bearer <token>`.
    """
    job_id, created = submit_job(body, store, runner, settings, idempotency_key)
    if not created:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"/api/jobs/{job_id}"
    return job_public(store.get_job(job_id))


@router.get("", response_model=JobPage, responses=responses(422),
            summary="List jobs, newest first, a page at a time")
def list_jobs(
    request: Request, store: StoreDep, settings: SettingsDep,
    limit: Annotated[int, Query(ge=1, description="Page size (at most AUV_PAGE_SIZE_MAX, "
                                "which GET /api/limits shows).",
                                json_schema_extra={SETTING_MAX: "page_size_max"})] = 20,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    status: Annotated[JobStatus | None, Query(description="Only jobs in this state.")] = None,
) -> JobPage:
    if limit > settings.page_size_max:
        msg = f"at most {settings.page_size_max} (AUV_PAGE_SIZE_MAX)"
        raise ProblemError(422, f"limit: {msg}", [FieldError(field="limit", message=msg)])
    rows, total = store.list_jobs(limit, offset, status)
    nxt = None
    if offset + len(rows) < total:
        q = f"limit={limit}&offset={offset + limit}" + (f"&status={status}" if status else "")
        nxt = f"/api/jobs?{q}"
    return JobPage(items=[job_public(r) for r in rows], total=total, limit=limit,
                   offset=offset, next=nxt)


@router.get("/{job_id}", response_model=JobPublic, responses=responses(404),
            summary="A job's status and progress, and its results once it has ended")
def get_job(job_id: JobId, store: StoreDep) -> JobPublic:
    try:
        return job_public(store.get_job(job_id), store)
    except JobNotFound:
        raise _not_found(job_id) from None


@router.delete("/{job_id}", response_model=JobPublic, responses=responses(401, 404, 409),
               dependencies=[Depends(require_token)],
               summary="Cancel a job: queued runs are dropped, running ones finish")
def cancel_job(job_id: JobId, store: StoreDep) -> JobPublic:
    try:
        return job_public(store.cancel_job(job_id), store)
    except JobNotFound:
        raise _not_found(job_id) from None
    except JobConflict as exc:
        msg = f"the job has already {'been ' if str(exc) == 'cancelled' else ''}{exc}"
        raise ProblemError(409, msg, [FieldError(field="job_id", message=msg)]) from None


_CONTRACT = ("reached", "collided", "min_clearance", "path_length", "travel_time", "steps",
             "step_time_ms", "infeasible_steps")


def _csv(job_id: str, runs: list[dict[str, Any]]) -> str:
    param_keys = sorted({k for r in runs for k in r["params"]})
    extra = sorted({k for r in runs for k in (r["metrics"] or {})
                    if k not in _CONTRACT and k != "planner"})

    def flat(prefix: str, v: Any) -> dict[str, Any]:
        if isinstance(v, dict):
            out: dict[str, Any] = {}
            for k, sub in v.items():
                out.update(flat(f"{prefix}.{k}", sub))
            return out
        return {prefix: v}

    rows = []
    for r in runs:
        m = r["metrics"] or {}
        row = {"job_id": job_id, "index": r["idx"], "run_status": r["status"],
               "planner": r["planner"], "seed": r["seed"]}
        row.update({f"param.{k}": r["params"].get(k) for k in param_keys})
        for k in (*_CONTRACT, *extra):
            row.update(flat(k, m.get(k)) if isinstance(m.get(k), dict) else {k: m.get(k)})
        row.update({"attempts": r["attempts"], "error": r["error"]})
        rows.append(row)
    header: list[str] = []
    for row in rows:
        header += [k for k in row if k not in header]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=header or ["job_id", "index"], lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return buf.getvalue()


@router.get("/{job_id}/results", response_model=JobResults,
            responses={**_CSV, **responses(404, 422)},
            summary="The runs' metrics so far, as JSON or CSV")
def job_results(
    request: Request, job_id: JobId, store: StoreDep,
    format: Annotated[Literal["json", "csv"] | None, Query(
        description="json or csv (default: from the Accept header, else json)")] = None,
):
    try:
        job = store.get_job(job_id)
    except JobNotFound:
        raise _not_found(job_id) from None
    runs = store.runs(job_id)
    accept = request.headers.get("accept", "")
    if format == "csv" or (format is None and "text/csv" in accept):
        return Response(_csv(job_id, runs), media_type="text/csv; charset=utf-8", headers={
            "Content-Disposition": f'attachment; filename="job-{job_id}.csv"'})
    body = JobResults(job_id=job_id, status=job["status"],
                      complete=job["counts"]["queued"] + job["counts"]["running"] == 0,
                      runs=[_run(r) for r in runs])
    return JSONResponse(body.model_dump(mode="json"))


PAGE_SAMPLES = 2000  # default samples of a trajectory page
MAX_PAGE_SAMPLES = 20_000  # about 1.7 MB of JSON


@router.get("/{job_id}/runs/{index}", response_model=RunDetail, responses=responses(404, 503),
            summary="One run with its scenario and a page of its trajectory")
def job_run(job_id: JobId, index: Annotated[int, Path(ge=0, le=10**9)], store: StoreDep,
            offset: Annotated[int, Query(ge=0, le=10**9, description="First trajectory "
                                         "sample of the page.")] = 0,
            limit: Annotated[int, Query(ge=1, le=MAX_PAGE_SAMPLES, description="Samples "
                                        "in the page.")] = PAGE_SAMPLES):
    """`trajectory` holds samples `offset` to `offset + limit` of the run's trajectory;
    `trajectory_page.next` links the next page (null on the last)."""
    r = store.run(job_id, index, offset, limit)
    if r is None:
        try:
            store.get_job(job_id)
        except JobNotFound:
            raise _not_found(job_id) from None
        msg = f"job '{job_id}' has no run {index}"
        raise ProblemError(404, msg, [FieldError(field="index", message=msg)])
    pub = _run(r)
    info = r["page"]
    if info is not None:
        more = offset + limit < info["samples"]
        info = {**info, "next": (f"/api/jobs/{job_id}/runs/{index}?offset={offset + limit}"
                                 f"&limit={limit}") if more else None}
    # the page as it is: its columns are floats (or None) already; validating thousands of
    # them again as a RunDetail cost more than reading them
    return Response(page_json({**pub.model_dump(mode="json"), "scenario": r["scenario"],
                               "trajectory_page": info}, "trajectory", r["trajectory"]),
                    media_type="application/json")


PIECE = 2000  # trajectory values encoded per json.dumps call


def _dumps(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False, separators=(",", ":"))


def page_json(doc: dict[str, Any], key: str, columns: dict[str, list] | None) -> bytes:
    """`doc` with `doc[key] = columns` as JSON (what JSONResponse writes), the columns
    encoded PIECE values at a time: one json.dumps call holds the GIL throughout (a
    20,000-sample page took 250-460 ms at load 15), so the event loop answered nobody
    meanwhile; between the pieces it does."""
    if columns is None:
        return _dumps({**doc, key: None}).encode()
    cols = ",".join(
        _dumps(k) + ":[" + ",".join(_dumps(v[i:i + PIECE])[1:-1]
                                   for i in range(0, len(v), PIECE)) + "]"
        if isinstance(v, list) else _dumps(k) + ":" + _dumps(v)
        for k, v in columns.items())
    head = _dumps(doc)
    return (head[:-1] + ("," if doc else "") + _dumps(key) + ":{" + cols + "}}").encode()
