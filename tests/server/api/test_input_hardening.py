"""Bad input never gives a 5xx (issue 10, points 3, 8, 9, 10) and the docs page works
offline (issue 9)."""

from __future__ import annotations

import json
import re
import threading
import time

import httpx
import pytest
import uvicorn
from fastapi.testclient import TestClient

from server.app import create_app
from tests.helpers.rest import free_port, test_settings, tiny, wait_job

DEEP = "[" * 900 + "]" * 900


def _raw(scenario_text: str, where: str) -> tuple[str, str, str]:
    """(path, body text, field prefix) putting a scenario's text where an endpoint reads it."""
    return {
        "plan": ("/api/plan", scenario_text, ""),
        "validate": ("/api/scenarios/validate", scenario_text, ""),
        "jobs": ("/api/jobs", '{"runs": [' + scenario_text + "]}", "runs[0]."),
        "fields": ("/api/fields", '{"scenario": ' + scenario_text + "}", "scenario."),
    }[where]


def _with(text_changes: dict[str, str]) -> str:
    """tiny() as JSON text with some top-level values replaced by raw JSON text."""
    base = tiny(**{k: 0 for k in text_changes})
    text = json.dumps(base)
    for k, raw in text_changes.items():
        text = text.replace(f'"{k}": 0', f'"{k}": {raw}', 1)
    return text


ENDPOINTS = ["plan", "validate", "jobs", "fields"]


@pytest.mark.parametrize("where", ENDPOINTS)
@pytest.mark.parametrize("raw, field, words", [
    ('{"x": ' + DEEP + "}", "metadata.x[0][0]", "nested more than 64 levels"),
    ('"\\ud800"', "name", "surrogate"),
    ('{"a": NaN}', "metadata.a", "finite"),
    ('{"a": [1, Infinity]}', "metadata.a[1]", "finite"),
])
def test_unrepresentable_values_are_422_naming_the_field(client, where, raw, field, words):
    key = "name" if field == "name" else "metadata"
    path, body, prefix = _raw(_with({key: raw}), where)
    r = client.post(path, content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    err = r.json()["errors"][0]
    assert err["field"].startswith(prefix + field), err
    assert words in err["message"]


def test_a_lone_surrogate_in_a_job_label_is_refused(client):
    r = client.post("/api/jobs", content='{"label": "\\udfff", "scenario": "convergence"}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "label"


def test_nesting_deeper_than_the_json_decoder_goes_is_422_too(client):
    body = '{"scenario": ' + "[" * 100_000 + "]" * 100_000 + "}"
    r = client.post("/api/fields", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "nested" in r.json()["errors"][0]["message"]


@pytest.mark.parametrize("width", ['"20"', "true"])
def test_numbers_are_strict_over_rest(client, width):
    text = json.dumps(tiny()).replace('"width": 20.0', f'"width": {width}')
    r = client.post("/api/plan", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "map.width", r.text


def test_errors_in_the_runs_form_name_the_full_path(client):
    r = client.post("/api/jobs", json={"runs": [tiny(), tiny(start={"x": 10.0, "y": 10.0})]})
    assert r.status_code == 422
    err = r.json()["errors"][0]
    assert err["field"] == "runs[1].start" and err["message"] == "lies inside obstacles[0]"
    r = client.post("/api/fields", json={"scenario": tiny(start={"x": 10.0, "y": 10.0})})
    assert r.json()["errors"][0]["field"] == "scenario.start"


def test_a_bad_format_query_is_named_as_such(client):
    r = client.get("/api/fields", params={"scenario": "convergence", "format": "gif"})
    assert r.status_code == 422
    err = r.json()["errors"][0]
    assert err["field"] == "format" and "json" in err["message"] and "png" in err["message"]
    assert "format 1" not in r.text
    job = client.post("/api/jobs", json={"scenario": tiny(simulation={"max_time": 5.0})}).json()
    wait_job(client, job["id"])
    r = client.get(f"/api/jobs/{job['id']}/results", params={"format": "xml"})
    assert r.status_code == 422 and "csv" in r.json()["errors"][0]["message"]
    assert "format 1" not in r.text
    # the scenario's own format keeps its message
    r = client.post("/api/plan", json=tiny(format=2))
    assert r.json()["errors"][0] == {"field": "format",
                                     "message": "only format 1 is supported by this version"}


def test_an_unexpected_error_is_a_500_problem_and_the_connection_stays_usable(tmp_path):
    app = create_app(test_settings(tmp_path))

    @app.get("/api/boom", include_in_schema=False)
    def boom():
        raise RuntimeError("something unforeseen")

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="critical"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 30
        while not server.started and time.monotonic() < deadline:
            time.sleep(0.05)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
            r = c.get("/api/boom")
            assert r.status_code == 500
            assert r.headers["content-type"] == "application/problem+json"
            assert r.json()["detail"] == "internal error: RuntimeError"
            assert r.headers.get("connection") != "close"
            # the same keep-alive connection answers the next request
            r2 = c.get("/api/health")
            assert r2.status_code == 200
            assert r2.extensions["network_stream"] is r.extensions["network_stream"]
    finally:
        server.should_exit = True
        thread.join(timeout=30)


def test_the_docs_page_and_its_assets_come_from_this_server(client):
    page = client.get("/docs")
    assert page.status_code == 200
    urls = re.findall(r"""(?:src|href)=['"]([^'"]+)['"]""", page.text)
    assets = [u for u in urls if u.endswith((".js", ".css"))]
    assert assets and all(u.startswith("/") and not u.startswith("//") for u in assets), urls
    assert "cdn" not in page.text.lower()
    for u in assets:
        r = client.get(u)
        assert r.status_code == 200 and len(r.content) > 10_000, u
    assert client.get("/redoc").status_code == 200


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with TestClient(create_app(test_settings(tmp_path_factory.mktemp("input")))) as c:
        yield c
