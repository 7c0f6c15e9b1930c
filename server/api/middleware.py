"""The API's ASGI layers: the Host header check, a cap on request bodies (checked on
Content-Length and while the body streams in), a guard that answers unexpected errors
as 500 problems, and the route class that checks JSON bodies."""

from __future__ import annotations

import ipaddress
import json
import logging
import socket
from collections.abc import Callable
from typing import Any

import anyio
from fastapi.routing import APIRoute
from pydantic import TypeAdapter
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.api import bodies
from server.api.problems import (
    PROBLEM_MEDIA,
    TYPE_BASE,
    FieldError,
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
    """A request whose JSON body was decoded, checked and validated off the event loop
    by its route (server/api/bodies.py): `json()` answers that value."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):  # a route without a declared body
            body = await self.body()
            self._json = await anyio.to_thread.run_sync(
                bodies.prepare, body, None, _max_values(self))
        return self._json


def _max_values(request: Request) -> int:
    return request.app.state.settings.max_json_values


def _is_json(request: Request) -> bool:
    """Whether FastAPI would read this body as JSON (no content type, or a JSON one)."""
    ctype = request.headers.get("content-type")
    if not ctype:
        return True
    main = ctype.partition(";")[0].strip().lower()
    return main.startswith("application/") and (main.endswith("/json")
                                                 or main.endswith("+json"))


class CheckedRoute(APIRoute):
    """The route class of every API router: a body is decoded, checked (depth, lone
    surrogates, non-finite numbers, AUV_MAX_JSON_VALUES) and, for a body declared
    `Annotated[Model, Body(), bodies.CHECKED]`, validated against its model, all in a
    worker thread (at most BODY_THREADS at once per app), so a large or hostile body
    never holds the event loop. FastAPI then takes the validated value as it is."""

    def get_route_handler(self) -> Callable:
        handler = super().get_route_handler()
        field = self.body_field
        adapter = None
        if field is not None and any(m is bodies.CHECKED for m in field.field_info.metadata):
            adapter = TypeAdapter(field.field_info.annotation)

        async def checked(request: Request) -> Response:
            req = CheckedRequest(request.scope, request.receive)
            if field is not None:
                raw = await req.body()
                if raw:
                    value = await anyio.to_thread.run_sync(
                        bodies.prepare, raw, adapter, _max_values(req), _is_json(req),
                        limiter=_body_limiter(req))
                    req._json = bodies.Prevalidated(value) if adapter is not None else value
            return await handler(req)

        return checked


BODY_THREADS = 2


def _body_limiter(request: Request) -> anyio.CapacityLimiter:
    """The app's limiter of bodies decoded at once (made on first use: it needs the
    running event loop)."""
    state = request.app.state
    if not hasattr(state, "body_limiter"):
        state.body_limiter = anyio.CapacityLimiter(BODY_THREADS)
    return state.body_limiter


def is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


WILDCARD_BINDS = ("0.0.0.0", "::", "")


def machine_addresses() -> list[str]:
    """Every IP address of this machine's network interfaces (IPv4 first, then IPv6;
    loopback included, link-local IPv6 without its zone), as a Host header names them."""
    import psutil

    v4, v6 = [], []
    for addrs in psutil.net_if_addrs().values():
        for a in addrs:
            if a.family == socket.AF_INET:
                v4.append(a.address)
            elif a.family == socket.AF_INET6:
                v6.append(a.address.partition("%")[0].lower())
    return list(dict.fromkeys(v4 + v6))


def lan_names(bound: str) -> list[str]:
    """What a machine on the network types to reach a server bound to `bound`: for a
    wildcard bind every non-loopback address of this machine (IPv4 first, link-local IPv6
    left out) and its host name; otherwise the bound address itself (when not loopback)."""
    if bound not in WILDCARD_BINDS:
        return [] if is_loopback(bound) else [bound.strip("[]")]
    out = []
    for addr in machine_addresses():
        ip = ipaddress.ip_address(addr)
        if not (ip.is_loopback or ip.is_link_local):
            out.append(addr)
    host = socket.gethostname()
    if host and not is_loopback(host):
        out.append(host)
    return out


def accepted_hosts(bound: str, extra: str = "") -> frozenset[str] | None:
    """Host header names a server bound to `bound` answers (None: any). Loopback names
    always (a loopback client reaches every bind); the bound address, and for a bind
    beyond loopback the machine's names, and for a wildcard bind every address of every
    interface (what a student on the LAN types); then AUV_ALLOWED_HOSTS. The same rule
    guards the live view's own port (server/live/guard.py)."""
    names = {"localhost", "127.0.0.1", "::1", bound.strip("[]").lower()}
    if not is_loopback(bound):
        host = socket.gethostname()
        names |= {host.lower(), socket.getfqdn().lower()}
        if bound in WILDCARD_BINDS:
            try:
                names |= {str(info[4][0]).lower() for info in socket.getaddrinfo(host, None)}
            except OSError:
                pass
            names |= {a.lower() for a in machine_addresses()}
    for item in extra.split(","):
        item = item.strip().lower()
        if item == "*":
            return None
        if item:
            names.add(item.strip("[]"))
    names.discard("")
    return frozenset(names)


def host_name(header: str) -> str:
    """'Example.org:8000' -> 'example.org'; '[::1]:8000' -> '::1'."""
    header = header.strip().lower()
    if header.startswith("["):
        return header[1:].partition("]")[0]
    if header.count(":") == 1:
        return header.partition(":")[0]
    return header


class HostCheck:
    """Answer only requests addressed to this server: a Host header naming another site
    (a DNS-rebinding page in the user's browser) gets 421, before any route runs."""

    def __init__(self, app: ASGIApp, hosts: frozenset[str] | None):
        self.app = app
        self.hosts = hosts

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self.hosts is None or scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        raw = headers.get(b"host", b"").decode("latin-1")
        if host_name(raw) in self.hosts:
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
            return
        msg = (f"this server does not answer for host '{raw[:200]}' (accepted: "
               f"{', '.join(sorted(self.hosts))}; add names with AUV_ALLOWED_HOSTS)")
        response = problem_response(Request(scope), 421, msg,
                                    [FieldError(field="header.host", message=msg)])
        await response(scope, receive, send)
