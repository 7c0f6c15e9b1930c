"""The API's ASGI layers: a cap on request bodies (checked on Content-Length and while
the body streams in), a guard that answers unexpected errors as 500 problems, and the
route class that checks JSON bodies."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from typing import Any

from fastapi.routing import APIRoute
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from planner.scenario import MAX_JSON_DEPTH, json_value_errors
from server.problems import (
    PROBLEM_MEDIA,
    TYPE_BASE,
    FieldError,
    ProblemError,
    problem_response,
)

log = logging.getLogger("server")


class BodyTooLarge(HTTPException):
    """Raised while reading a body that grows past the cap: answered as a 413 problem."""


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                n = -1
            if n > self.max_bytes:
                await self._reject(scope, send, n)
                return
        seen = 0
        started = False

        async def limited() -> Message:
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.max_bytes:
                    raise BodyTooLarge(413, self._detail(seen))
            return msg

        async def tracking_send(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, limited, tracking_send)
        except BodyTooLarge:
            if not started:
                await self._reject(scope, send, seen)

    def _detail(self, n: int) -> str:
        size = f"at least {n}" if n >= 0 else "an unknown number of"
        return (f"the request body has {size} bytes, more than the limit {self.max_bytes} "
                "(AUV_MAX_REQUEST_BYTES); send fewer runs per job or a smaller scenario")

    async def _reject(self, scope: Scope, send: Send, n: int) -> None:
        detail = self._detail(n)
        body = json.dumps({
            "type": TYPE_BASE + "too-large", "title": "Content too large", "status": 413,
            "detail": detail, "instance": scope.get("path"),
            "errors": [{"field": "(body)", "message": detail}],
        }).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", PROBLEM_MEDIA.encode()),
                                (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})


class CrashGuard:
    """Any unexpected error becomes a well-formed 500 problem, and the connection stays
    usable: the exception stops here (logged), so uvicorn never sees it."""

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking_send(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception as exc:
            log.exception("unhandled error on %s %s", scope.get("method"), scope.get("path"))
            if started:  # half an answer is out: nothing well-formed can follow
                raise
            response = problem_response(
                Request(scope), 500, f"internal error: {type(exc).__name__}",
                [FieldError(field="(server)", message=str(exc)[:500] or type(exc).__name__)])
            await response(scope, receive, send)


class CheckedRequest(Request):
    """A request whose JSON body holds only what a scenario file can: no nesting deeper
    than MAX_JSON_DEPTH, no lone surrogates, no NaN or Infinity. Anything else is a 422
    naming the field, before any model sees (or later fails to serialize) it."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
            try:
                data = json.loads(body)
            except RecursionError:
                msg = f"nested more than {MAX_JSON_DEPTH} levels deep"
                raise ProblemError(422, f"(body): {msg}", [f"(body): {msg}"]) from None
            bad = json_value_errors(data)
            if bad:
                raise ProblemError(422, bad[0] + (f" (and {len(bad) - 1} more)"
                                                  if len(bad) > 1 else ""), bad)
            self._json = data
        return self._json


class CheckedRoute(APIRoute):
    """The route class of every API router: JSON bodies are read by CheckedRequest."""

    def get_route_handler(self) -> Callable:
        handler = super().get_route_handler()

        async def checked(request: Request) -> Response:
            return await handler(CheckedRequest(request.scope, request.receive))

        return checked
