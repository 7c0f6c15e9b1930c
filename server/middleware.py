"""A cap on request bodies, checked on Content-Length and while the body streams in."""

from __future__ import annotations

import json

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.problems import PROBLEM_MEDIA, TYPE_BASE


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
