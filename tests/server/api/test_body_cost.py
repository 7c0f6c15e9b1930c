"""A hostile JSON body costs a bounded amount, off the event loop, and its error report is
bounded too (issue 20, point 1: 180,000 unknown keys got an 11.2 MB 422 after 4.8 s of a
frozen event loop)."""

from __future__ import annotations

import json
import threading

import pytest
from fastapi.testclient import TestClient

from server.api import bodies
from server.app import create_app
from tests.helpers.rest import test_settings, tiny


def _keys(n: int) -> bytes:
    return ("{" + ",".join(f'"k{i}":0' for i in range(n)) + "}").encode()


@pytest.fixture
def low_cap(client):
    state = client.app.state
    before = state.settings
    state.settings = before.model_copy(update={"max_json_values": 5000})
    yield client
    state.settings = before


@pytest.mark.parametrize("path", ["/api/jobs", "/api/plan", "/api/fields",
                                  "/api/scenarios/coast", "/api/scenarios/validate"])
def test_over_the_value_cap_is_413_before_any_model_sees_it(low_cap, path):
    r = low_cap.post(path, content=_keys(6000), headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text
    body = r.json()
    assert body["errors"] == [{"field": "(body)", "message": body["detail"][8:]}]
    assert "more than 5,000 values" in body["detail"] and "AUV_MAX_JSON_VALUES" in body["detail"]


def test_the_reported_body_of_180000_unknown_keys_is_a_small_413(tmp_path):
    with TestClient(create_app(test_settings(tmp_path, max_request_bytes=4 * 2**20))) as c:
        body = _keys(180_000)
        assert len(body) > 2_000_000
        r = c.post("/api/jobs", content=body, headers={"content-type": "application/json"})
        assert r.status_code == 413 and len(r.content) < 1000, r.text[:300]
        assert "AUV_MAX_JSON_VALUES" in r.json()["detail"]


def test_many_errors_are_reported_as_the_first_twenty_and_a_count(client):
    r = client.post("/api/jobs", content=_keys(20_000), headers={"content-type":
                                                                  "application/json"})
    assert r.status_code == 422, r.text
    body = r.json()
    assert len(body["errors"]) == 20 and body["error_count"] == 20_000
    assert body["errors"][0] == {"field": "k0", "message": "Extra inputs are not permitted"}
    assert body["detail"].endswith("(and 19,999 more)") and len(r.content) < 10_000
    r = client.post("/api/scenarios/validate", content=_keys(20_000),
                    headers={"content-type": "application/json"})
    v = r.json()
    assert r.status_code == 200 and not v["valid"] and len(v["errors"]) == 20
    assert v["error_count"] >= 20_000


def test_a_body_is_decoded_off_the_event_loop(client, monkeypatch):
    """While a body is being decoded and validated, the server answers other requests."""
    entered, gate, waited_out = threading.Event(), threading.Event(), []
    real = bodies.prepare

    def held(*args):
        entered.set()
        waited_out.append(not gate.wait(timeout=20))  # True: nobody released it in time
        return real(*args)

    monkeypatch.setattr(bodies, "prepare", held)
    answers: dict = {}
    post = threading.Thread(target=lambda: answers.update(
        job=client.post("/api/jobs", content=json.dumps({"runs": [tiny()]}),
                        headers={"content-type": "application/json"})))
    post.start()
    assert entered.wait(timeout=20)
    assert client.get("/api/health").status_code == 200  # answered while it is held
    gate.set()
    post.join(timeout=30)
    assert waited_out == [False]  # released by us after health answered, not by its timeout
    assert answers["job"].status_code == 202, answers["job"].text
