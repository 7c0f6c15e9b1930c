"""The OpenAPI schema as this server behaves, and methods answered as it says.

- Bounds that are settings are written into the schema from the settings in force: a
  parameter declared with `json_schema_extra={SETTING_MAX: "page_size_max"}` gets that
  setting as its maximum (`limit` of GET /api/jobs), and the arrays the server caps
  (obstacles, polygon points, raster rows, a job's runs) their AUV_MAX_* as maxItems.
- `MethodCheck` answers a method the schema does not list for a path with 405 and an
  `Allow` header naming those it does, choosing the path as OpenAPI does: a concrete
  path (`/api/scenarios/coast`) before a templated one (`/api/scenarios/{name}`), and
  every method of the path's operations (`GET` and `DELETE` of `/api/jobs/{job_id}`,
  which are two routes; Starlette's own 405 named the first route's only).
"""

from __future__ import annotations

import re
from typing import Any

from fastapi import FastAPI
from starlette.requests import Request
from starlette.types import ASGIApp, Receive, Scope, Send

from server.api.problems import FieldError, problem_response

SETTING_MAX = "x-maximum-setting"
_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}


# Arrays the server caps lower than the scenario contract does: (schema, property, setting)
ITEM_LIMITS = (("Scenario", "obstacles", "max_obstacles"),
               ("PolygonObstacle", "points", "max_vertices"),
               ("RasterObstacle", "rows", "max_vertices"),
               ("JobCreate", "runs", "max_runs_per_job"))


def install(app: FastAPI, settings: Any) -> None:
    """`app.openapi()` with the settings' bounds written in: parameter maxima, and the
    arrays of ITEM_LIMITS capped at their setting (AUV_MAX_OBSTACLES, ...), so the schema
    says what a request to this server may hold."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = build()
            for item in schema.get("paths", {}).values():
                for op in item.values():
                    for param in op.get("parameters", []) if isinstance(op, dict) else []:
                        sch = param.get("schema", {})
                        name = sch.pop(SETTING_MAX, None)
                        if name is not None:
                            sch["maximum"] = getattr(settings, name)
            components = schema.get("components", {}).get("schemas", {})
            for model, prop, name in ITEM_LIMITS:
                # a model whose input and output schemas differ is named "<model>-Input"
                # where it is a request body
                body = components.get(model) or components.get(f"{model}-Input", {})
                node = body.get("properties", {}).get(prop)
                for arr in [node, *((node or {}).get("anyOf") or [])]:
                    if isinstance(arr, dict) and arr.get("type") == "array":
                        arr["maxItems"] = min(arr.get("maxItems", 2**62),
                                              getattr(settings, name))
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def _pattern(template: str) -> re.Pattern[str]:
    parts = re.split(r"(\{[^}]+\})", template)
    return re.compile("^" + "".join(
        (".+" if p.endswith(":path}") else "[^/]+") if p.startswith("{") else re.escape(p)
        for p in parts) + "$")


class MethodCheck:
    """405 with `Allow` for a method the schema does not list on a path it has."""

    def __init__(self, app: ASGIApp):
        self.app = app
        self._paths: tuple[dict[str, set[str]], list[tuple[re.Pattern[str], set[str]]]] | None
        self._paths = None

    def _table(self, scope: Scope):
        if self._paths is None:
            schema = scope["app"].openapi()
            concrete: dict[str, set[str]] = {}
            templated: list[tuple[re.Pattern[str], set[str]]] = []
            for path, item in schema.get("paths", {}).items():
                methods = {m.upper() for m in item if m in _METHODS}  # no implied HEAD:
                # FastAPI routes only the methods declared
                if "{" in path:
                    templated.append((_pattern(path), methods))
                else:
                    concrete[path] = methods
            self._paths = (concrete, templated)
        return self._paths

    def allowed(self, scope: Scope) -> set[str] | None:
        concrete, templated = self._table(scope)
        path = scope["path"]
        if path in concrete:
            return concrete[path]
        found: set[str] = set()
        for pattern, methods in templated:
            if pattern.match(path):
                found |= methods
        return found or None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        allowed = self.allowed(scope)
        if allowed is None or scope["method"] in allowed:
            await self.app(scope, receive, send)
            return
        allow = ", ".join(sorted(allowed))
        msg = f"{scope['method']} is not allowed on {scope['path'][:200]}; it answers {allow}"
        response = problem_response(Request(scope), 405, msg,
                                    [FieldError(field="method", message=msg)],
                                    headers={"Allow": allow})
        await response(scope, receive, send)
