"""Errors as RFC 9457 problem details (`application/problem+json`), each naming its field.

Every error the API returns has `type`, `title`, `status`, `detail` and `errors`, a list
of `{"field": "obstacles[2].radius", "message": "..."}` with the field written the way
the scenario library writes it (dotted names, `[i]` for list items).
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Iterable, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from planner.contract.scenario import error_messages

MAX_REPORTED = 20  # errors listed in one problem; `error_count` says how many there were
PROBLEM_MEDIA = "application/problem+json"
TYPE_BASE = "https://auv-sandbox.invalid/problems/"  # stable identifiers, not fetchable pages
log = logging.getLogger("server")

_TITLES = {
    400: "Bad request", 401: "Unauthorized", 404: "Not found", 405: "Method not allowed",
    406: "Not acceptable", 409: "Conflict", 413: "Content too large",
    415: "Unsupported media type", 421: "Misdirected request", 422: "Invalid input",
    500: "Internal server error", 503: "Service unavailable", 504: "Timed out",
}
_TYPES = {400: "bad-request", 401: "unauthorized", 404: "not-found", 405: "method-not-allowed",
          406: "not-acceptable", 409: "conflict", 413: "too-large", 415: "unsupported-media",
          421: "misdirected", 422: "invalid-input", 500: "internal", 503: "unavailable",
          504: "timeout"}


class FieldError(BaseModel):
    field: str = Field(description="Where: 'obstacles[2].radius', 'runs[1].map.width', ...")
    message: str


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str
    title: str
    status: int
    detail: str
    instance: str | None = None
    errors: list[FieldError] = Field(default_factory=list, description=f"The fields at "
                                     f"fault: the first {MAX_REPORTED}.")
    error_count: int = Field(0, description="How many errors were found (more than "
                             "`errors` lists when over its cap).")


class ProblemError(StarletteHTTPException):
    """Raise to answer a problem; `errors` are 'field: message' strings or FieldErrors.
    An HTTPException, so it also passes through FastAPI's own body reading."""

    def __init__(self, status: int, detail: str,
                 errors: Iterable[str | FieldError] = (), type_: str | None = None,
                 headers: dict[str, str] | None = None):
        super().__init__(status, detail, headers)
        self.status = status
        self.errors = [e if isinstance(e, FieldError) else split_error(e) for e in errors]
        self.type = type_ or _TYPES.get(status, "error")
        self.error_count = len(self.errors)


def split_error(text: str, prefix: str = "") -> FieldError:
    """'obstacles[2].radius: must be > 0' -> FieldError, the field prefixed by `prefix`."""
    field, sep, message = text.partition(": ")
    if not sep or " " in field.strip("()"):
        field, message = "(root)", text
    return FieldError(field=join_field(prefix, field), message=message)


def join_field(prefix: str, field: str) -> str:
    if not prefix:
        return field
    if field in ("(root)", ""):
        return prefix
    return prefix + field if field.startswith("[") else f"{prefix}.{field}"


def validation_errors(errors: Iterable[dict[str, Any]], prefix: str = "") -> list[FieldError]:
    """FastAPI's request errors, formatted by the scenario library's one formatter
    (`planner.contract.scenario.error_messages`): body fields by their full path, query
    parameters by name, path and header parameters as 'path.x' and 'header.x'."""
    out = []
    for err in errors:
        loc = list(err.get("loc", ()))
        kind = loc.pop(0) if loc and loc[0] in ("body", "query", "path", "header") else "body"
        if err.get("type") == "json_invalid":
            ctx = err.get("ctx") or {}
            out.append(FieldError(field="(body)",
                                  message=f"not valid JSON: {ctx.get('error', err.get('msg'))}"))
            continue
        where = prefix if kind == "body" else (f"{kind}." if kind in ("path", "header") else "")
        if kind != "body" and loc:
            where += str(loc.pop(0))
        for text in error_messages([{**err, "loc": tuple(loc)}], where):
            out.append(split_error(text))
    return out


def clean_text(text: str) -> str:
    """Text that can be sent: lone surrogates (not UTF-8) shown as \\udXXX escapes."""
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def invalid_problem(errors: list[dict[str, Any]], total: int | None = None) -> ProblemError:
    """A 422 from pydantic errors (`loc` starting with body/query/path/header), the first
    MAX_REPORTED of them formatted, `total` (default: len(errors)) counted."""
    formatted = validation_errors(errors[:MAX_REPORTED])
    total = max(total if total is not None else len(errors), len(formatted))
    first = formatted[0] if formatted else None
    detail = f"{first.field}: {first.message}" if first else "invalid request"
    if total > 1:
        detail += f" (and {total - 1:,} more)"
    out = ProblemError(422, detail, formatted)
    out.error_count = total
    return out


def problem_response(request: Request | None, status: int, detail: str,
                     errors: Sequence[FieldError] = (), type_: str | None = None,
                     headers: dict[str, str] | None = None,
                     error_count: int | None = None) -> JSONResponse:
    """The problem body; at most MAX_REPORTED errors listed, `error_count` all of them."""
    body = Problem(
        type=TYPE_BASE + (type_ or _TYPES.get(status, "error")),
        title=_TITLES.get(status, "Error"),
        status=status,
        detail=clean_text(detail[:2000]),
        instance=clean_text(str(request.url.path)) if request is not None else None,
        errors=[FieldError(field=clean_text(e.field[:500]), message=clean_text(e.message[:2000]))
                for e in list(errors)[:MAX_REPORTED]],
        error_count=max(error_count or 0, len(errors)),
    )
    return JSONResponse(body.model_dump(), status_code=status, media_type=PROBLEM_MEDIA,
                        headers=headers)


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError):
        return problem_response(request, exc.status, exc.detail, exc.errors, exc.type,
                                headers=exc.headers, error_count=exc.error_count)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        p = invalid_problem(list(exc.errors()))  # query and path parameters: a few errors
        return problem_response(request, 422, p.detail, p.errors, error_count=p.error_count)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no such endpoint: {request.method} {request.url.path}"
            errors = [FieldError(field="path", message=detail)]
        elif exc.status_code == 405:
            errors = [FieldError(field="method", message=f"{request.method} is not allowed")]
        elif exc.status_code == 413:
            errors = [FieldError(field="(body)", message=detail)]
        else:
            errors = [FieldError(field="(request)", message=detail)]
        return problem_response(request, exc.status_code, detail, errors,
                                headers=getattr(exc, "headers", None))

    try:
        from shapely.errors import GEOSException
    except ImportError:  # pragma: no cover
        GEOSException = None  # noqa: N806

    if GEOSException is not None:
        # The library lets GEOS errors on absurd coordinates escape its validation (see
        # docs/api.md, "Known library issues"); they are bad input, not a server fault.
        @app.exception_handler(GEOSException)
        async def _geometry(request: Request, exc: Exception):
            msg = (f"the obstacle geometry cannot be built ({exc}); coordinates and radii must "
                   "be finite and of a sensible size")
            return problem_response(request, 422, f"obstacles: {msg}",
                                    [FieldError(field="obstacles", message=msg)])

    @app.exception_handler(sqlite3.DatabaseError)
    async def _store(request: Request, exc: sqlite3.DatabaseError):
        from server.jobs.sqlite import RecordDamaged, is_damage

        store = getattr(request.app.state, "store", None)
        if store is not None:
            store.note_error(exc)
        if isinstance(exc, RecordDamaged):
            msg = (f"the job store is damaged: {exc}; the rest of it can still be read; the "
                   "operator should restore the store from a backup (or resubmit the job)")
        elif is_damage(exc):
            msg = (f"the job store is damaged ({exc}); the operator must stop the server, "
                   "move the store file aside and start again with --fresh-store, or "
                   "restore a backup")
        else:  # busy: its lock held from outside
            msg = f"the job store is busy ({exc}); retry in a few seconds"
            return problem_response(request, 503, msg, [FieldError(field="(store)",
                                    message=msg)], type_="store-busy",
                                    headers={"Retry-After": "5"})
        return problem_response(request, 503, msg, [FieldError(field="(store)", message=msg)],
                                type_="store-damaged")

    # Unexpected errors are answered by server.api.middleware.CrashGuard, not here: a handler
    # for Exception runs in Starlette's outermost middleware, which re-raises after
    # answering, and uvicorn then drops the keep-alive connection.


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` for the problem codes a route can answer."""
    ref = {"$ref": "#/components/schemas/Problem"}
    return {
        code: {"model": Problem, "description": _TITLES.get(code, "Error"),
               "content": {PROBLEM_MEDIA: {"schema": ref}}}
        for code in codes
    }
