"""The live view's own port under the API's host rules.

viser serves its page and its websocket on one port of its own. `guarded_viser(hosts,
...)` starts a `viser.ViserServer` whose every request passes `check(hosts, ...)` first: a
Host header naming another site (a DNS-rebinding page) gets 421, and a websocket opened by
a page whose `Origin` is not an accepted host (a page on another site driving a tab)
gets 403, before viser sees it. `hosts` is `server.api.middleware.accepted_hosts(...)`
(None accepts any Host and any Origin, as AUV_ALLOWED_HOSTS='*' does for the API).

viser builds its websocket server inside its constructor, with no hook for the request;
its `process_request` is wrapped by replacing `websockets.asyncio.server.serve` for the
constructor's duration only (under a lock: one construction at a time).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server as ws_server

from server.api.middleware import host_name

_BUILD = threading.Lock()


def origin_host(origin: str) -> str | None:
    """'http://Sandbox.lab:8000' -> 'sandbox.lab'; None for 'null' or no host."""
    try:
        return (urlsplit(origin.strip()).hostname or "").lower() or None
    except ValueError:
        return None


def check(hosts: frozenset[str] | None, host_header: str, origin: str | None,
          websocket: bool) -> tuple[int, str] | None:
    """(status, reason) refusing the request, or None to let it through."""
    if hosts is None:
        return None
    if host_name(host_header) not in hosts:
        return 421, (f"this server does not answer for host '{host_header[:200]}' (add "
                     "names with AUV_ALLOWED_HOSTS)")
    if websocket and origin is not None and origin_host(origin) not in hosts:
        return 403, (f"a page from '{origin[:200]}' may not open the live view (its host "
                     "is not an accepted one; add names with AUV_ALLOWED_HOSTS)")
    return None


def _guarded(inner: Callable | None, hosts: frozenset[str] | None,
             seen: Callable[[Any], None] | None) -> Callable:
    def process_request(connection, request):
        h = request.headers
        websocket = h.get("Upgrade", "").lower() == "websocket"
        refused = check(hosts, h.get("Host", ""), h.get("Origin"), websocket)
        if refused is not None:
            return connection.respond(*refused)
        if websocket and seen is not None:
            seen(connection)
        return inner(connection, request) if inner is not None else None
    return process_request


def guarded_viser(hosts: frozenset[str] | None,
                  on_websocket: Callable[[Any], None] | None = None,
                  **kwargs: Any) -> viser.ViserServer:
    """`viser.ViserServer(**kwargs)` whose port obeys `hosts` (see the module's text);
    `on_websocket(connection)` sees each accepted websocket's handshake (its request)."""
    original = ws_server.serve

    def serve(handler, *args, process_request=None, **kw):
        return original(handler, *args, **kw,
                        process_request=_guarded(process_request, hosts, on_websocket))

    with _BUILD:
        ws_server.serve = serve
        try:
            return viser.ViserServer(**kwargs)
        finally:
            ws_server.serve = original
