"""Addresses as one browser tab reaches this server, and what its websocket asked for.

A student on the LAN reaches the sandbox by another name than the teacher (an address,
the host name); the links a tab shows (a job's results, a share or follow link, the
class board) use the host that tab's browser used, on the API's port. The websocket's
handshake also carries the tab's role: viser's page connects to the path given by its
`?websocket=` parameter, which the landing page sets (`/`, `/fork/TOKEN`,
`/follow/SESSION`, `/class/CODE?name=...`; server/live/roles.py reads it).
"""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

from server.api.middleware import host_name


def handshake(server: Any, client_id: int) -> Any | None:
    """The websocket handshake request (`.path`, `.headers`) of a connected viser client,
    or None (gone). `server` is the `viser.ViserServer`; viser keeps each raw connection
    in its websocket server's `_live_connections` and has no public accessor."""
    ws = getattr(server, "_websock_server", None)
    conn = getattr(ws, "_live_connections", {}).get(client_id)
    return getattr(conn, "request", None)


def browser_host(request: Any | None, fallback: str = "127.0.0.1") -> str:
    """The host name (or address) the browser used, as it goes in a URL."""
    name = host_name(request.headers.get("Host", "")) if request is not None else ""
    name = name or fallback
    return f"[{name}]" if ":" in name else name


def api_base(request: Any | None, rest_url: str | None) -> str:
    """The REST API's address for this browser: its host, the API's scheme and port."""
    u = urlsplit(rest_url or "http://127.0.0.1:8000")
    fallback = u.hostname or "127.0.0.1"
    port = f":{u.port}" if u.port else ""
    return f"{u.scheme or 'http'}://{browser_host(request, fallback)}{port}"


def landing_base(request: Any | None, rest_url: str | None, bound: str) -> str:
    """The landing page's address for a link meant for other machines: the host this
    tab's browser used, unless that is a loopback name while the server is bound beyond
    loopback (the teacher on the server machine): then the machine's first LAN name."""
    from server.api.middleware import is_loopback, lan_names

    base = api_base(request, rest_url)
    host = urlsplit(base).hostname or ""
    if is_loopback(host):
        names = lan_names(bound)
        if names:
            u = urlsplit(base)
            name = names[0]
            return f"{u.scheme}://{f'[{name}]' if ':' in name else name}" + (
                f":{u.port}" if u.port else "")
    return base
