"""Errors as RFC 9457 problem details (`application/problem+json`), each naming its field.

Every error the API returns has `type`, `title`, `status`, `detail` and `errors`, a list
of `{"field": "obstacles[2].radius", "message": "..."}` with the field written the way
the scenario library writes it (dotted names, `[i]` for list items).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

PROBLEM_MEDIA = "application/problem+json"
TYPE_BASE = "https://auv-sandbox.invalid/problems/"  # stable identifiers, not fetchable pages
log = logging.getLogger("server")

_TITLES = {
    400: "Bad request", 404: "Not found", 405: "Method not allowed", 406: "Not acceptable",
    409: "Conflict", 413: "Content too large", 415: "Unsupported media type",
    422: "Invalid input", 500: "Internal server error", 503: "Service unavailable",
    504: "Timed out",
}
_TYPES = {400: "bad-request", 404: "not-found", 405: "method-not-allowed",
          406: "not-acceptable", 409: "conflict", 413: "too-large", 415: "unsupported-media",
          422: "invalid-input", 500: "internal", 503: "unavailable", 504: "timeout"}

# pydantic's tags for the members of a union; they are not fields of the request.
_UNION_TAGS = {"polygon", "circle", "raster", "Scenario", "str", "function-after",
               "function-plain", "json-or-python"}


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
    errors: list[FieldError] = Field(default_factory=list)


class ProblemError(Exception):
    """Raise to answer a problem; `errors` are 'field: message' strings or FieldErrors."""

    def __init__(self, status: int, detail: str,
                 errors: Iterable[str | FieldError] = (), type_: str | None = None):
        self.status = status
        self.detail = detail
        self.errors = [e if isinstance(e, FieldError) else split_error(e) for e in errors]
        self.type = type_ or _TYPES.get(status, "error")
        super().__init__(detail)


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


def format_loc(loc: Sequence[Any]) -> str:
    """pydantic's error location to 'runs[1].obstacles[0].radius'."""
    out = ""
    parts = list(loc)
    if parts and parts[0] in ("body", "query", "path", "header"):
        kind = parts.pop(0)
        if kind != "body" and parts:
            parts[0] = f"{kind}.{parts[0]}" if kind != "query" else parts[0]
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
            continue
        if part in _UNION_TAGS or str(part).startswith("function-"):
            continue
        if out.endswith("current") and part in ("uniform", "vortex", "grid"):
            continue  # the tag of environment.current's kind, not a field
        out += f".{part}" if out else str(part)
    return out or "(root)"


def validation_errors(errors: Iterable[dict[str, Any]], prefix: str = "") -> list[FieldError]:
    out = []
    for err in errors:
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        loc = format_loc(err.get("loc", ()))
        if err.get("type") == "literal_error" and loc.endswith("format"):
            msg = "only format 1 is supported by this version"
        if err.get("type") == "json_invalid":
            loc, msg = "(body)", f"not valid JSON: {err.get('ctx', {}).get('error', msg)}"
        if loc in ("(root)", "body") and ": " in msg:
            fe = split_error(msg)  # model-level errors already name their field
            out.append(FieldError(field=join_field(prefix, fe.field), message=fe.message))
        else:
            out.append(FieldError(field=join_field(prefix, loc), message=msg))
    return out


def problem_response(request: Request | None, status: int, detail: str,
                     errors: Sequence[FieldError] = (), type_: str | None = None,
                     headers: dict[str, str] | None = None) -> JSONResponse:
    body = Problem(
        type=TYPE_BASE + (type_ or _TYPES.get(status, "error")),
        title=_TITLES.get(status, "Error"),
        status=status,
        detail=detail,
        instance=str(request.url.path) if request is not None else None,
        errors=list(errors),
    )
    return JSONResponse(body.model_dump(), status_code=status, media_type=PROBLEM_MEDIA,
                        headers=headers)


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError):
        return problem_response(request, exc.status, exc.detail, exc.errors, exc.type)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        errors = validation_errors(exc.errors())
        first = errors[0] if errors else None
        detail = (f"{first.field}: {first.message}" if first else "invalid request")
        if len(errors) > 1:
            detail += f" (and {len(errors) - 1} more)"
        return problem_response(request, 422, detail, errors)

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

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(request, 500, f"internal error: {type(exc).__name__}",
                                [FieldError(field="(server)", message=str(exc)[:500])])


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` for the problem codes a route can answer."""
    ref = {"$ref": "#/components/schemas/Problem"}
    return {
        code: {"model": Problem, "description": _TITLES.get(code, "Error"),
               "content": {PROBLEM_MEDIA: {"schema": ref}}}
        for code in codes
    }
