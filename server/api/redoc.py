"""The /redoc page, offline: fastapi-offline serves ReDoc's script from this server, but
the script itself asks cdn.redoc.ly for Redocly's logo (the "API docs by Redocly" link
in the side menu), which an offline classroom cannot reach. This serves the same script
with that logo's address replaced by an inline image, and /redoc built on it."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import fastapi_offline
from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html
from fastapi.responses import HTMLResponse, Response

OUTSIDE_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"
INLINE_LOGO = "data:image/svg+xml,%3Csvg xmlns='http://www.w3.org/2000/svg'/%3E"
SCRIPT_URL = "/redoc-offline.js"


@lru_cache(maxsize=1)
def offline_script() -> bytes:
    path = Path(fastapi_offline.__file__).parent / "static" / "redoc.standalone.js"
    return path.read_bytes().replace(OUTSIDE_LOGO.encode(), INLINE_LOGO.encode())


def install_redoc(app: FastAPI, static_url: str = "/static-offline-docs") -> None:
    """/redoc on the offline script (the app is made with `redoc_url=None`)."""

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(openapi_url=app.openapi_url or "/openapi.json",
                              title=app.title + " - ReDoc", redoc_js_url=SCRIPT_URL,
                              with_google_fonts=False,
                              redoc_favicon_url=f"{static_url}/favicon.png")

    @app.get(SCRIPT_URL, include_in_schema=False)
    async def script() -> Response:
        return Response(offline_script(), media_type="text/javascript",
                        headers={"Cache-Control": "public, max-age=86400"})
