"""The OpenAPI schema says what the server does (issue 20, point 12): the largest page
size, the methods each path answers (405 with an Allow header naming all of them), and
the 404s of the live sessions' routes."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.live.app import live_router
from tests.helpers.rest import test_settings


def _limit_schema(app) -> dict:
    (p,) = [p for p in app.openapi()["paths"]["/api/jobs"]["get"]["parameters"]
            if p["name"] == "limit"]
    return p["schema"]


@pytest.mark.parametrize("page_max", [100, 500])
def test_the_page_size_maximum_in_the_schema_is_the_one_in_force(tmp_path, page_max):
    app = create_app(test_settings(tmp_path, page_size_max=page_max))
    assert _limit_schema(app)["maximum"] == page_max
    with TestClient(app) as client:
        assert client.get(f"/api/jobs?limit={page_max}").status_code == 200
        r = client.get(f"/api/jobs?limit={page_max + 1}")
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "limit"


def test_arrays_the_server_caps_say_so_in_the_schema(tmp_path):
    app = create_app(test_settings(tmp_path, max_obstacles=7, max_vertices=50,
                                   max_runs_per_job=9))
    schemas = app.openapi()["components"]["schemas"]
    # the request body's schema ("-Input" where pydantic's output schema differs)
    scenario = schemas.get("Scenario") or schemas["Scenario-Input"]
    assert scenario["properties"]["obstacles"]["maxItems"] == 7
    polygon = schemas.get("PolygonObstacle") or schemas["PolygonObstacle-Input"]
    assert polygon["properties"]["points"]["maxItems"] == 50
    runs = [b for b in schemas["JobCreate"]["properties"]["runs"]["anyOf"]
            if b.get("type") == "array"]
    assert runs[0]["maxItems"] == 9


@pytest.mark.parametrize("method, path, template, allow", [
    ("OPTIONS", "/api/scenarios/coast", "/api/scenarios/coast", "POST"),
    ("GET", "/api/scenarios/coast", "/api/scenarios/coast", "POST"),  # not .../{name}
    ("OPTIONS", "/api/jobs/abc", "/api/jobs/{job_id}", "DELETE, GET"),  # two routes
    ("PUT", "/api/jobs", "/api/jobs", "GET, POST"),
    ("PATCH", "/api/jobs/abc/runs/0", "/api/jobs/{job_id}/runs/{index}", "GET"),
])
def test_a_method_the_schema_does_not_list_is_405_naming_those_it_does(
        client, method, path, template, allow):
    r = client.request(method, path)
    assert r.status_code == 405, r.text
    assert r.headers["allow"] == allow
    assert r.headers["content-type"] == "application/problem+json"
    assert r.json()["errors"][0]["field"] == "method"
    assert {m.upper() for m in client.app.openapi()["paths"][template]} == \
        set(allow.split(", "))


def test_the_listed_methods_are_still_answered(client):
    assert client.get("/api/scenarios/convergence").status_code == 200
    assert client.get("/api/jobs/abc").status_code == 404
    assert client.delete("/api/jobs/abc").status_code == 404


def test_the_live_sessions_404_is_documented_and_answered_as_a_problem(tmp_path):
    def no_session(session_id):
        raise KeyError(session_id)

    live = SimpleNamespace(manager=SimpleNamespace(get=no_session, list=list), server=None,
                           viser_port=0)
    app = create_app(test_settings(tmp_path))
    app.include_router(live_router(live))
    paths = app.openapi()["paths"]
    for path in ("/live/sessions/{session_id}/scenario", "/live/sessions/{session_id}/state"):
        assert {"404", "503"} <= set(paths[path]["get"]["responses"]), path
    with TestClient(app) as client:
        r = client.get("/live/sessions/nope/state")
        assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"
        assert "nope" in r.json()["detail"]
