"""Who may ask what (issue 10, points 4, 5, 6): the fields cap, bundled names, the Host
header and the job token."""

from __future__ import annotations

import json
import logging
import socket
import threading
import time

from fastapi.testclient import TestClient

from server.api.bundled import _load
from server.api.middleware import accepted_hosts, host_name
from server.app import create_app
from tests.helpers.rest import test_settings, tiny


def test_field_requests_beyond_the_cap_get_503_with_retry_after(tmp_path):
    settings = test_settings(tmp_path, fields_concurrency=1)
    with TestClient(create_app(settings)) as client:
        big = {"scenario": tiny(map={"width": 220.0, "height": 220.0, "resolution": 1.0},
                                goal={"x": 200.0, "y": 200.0})}
        first: dict = {}
        t = threading.Thread(target=lambda: first.update(r=client.post("/api/fields",
                                                                       json=big)))
        t.start()
        deadline = time.monotonic() + 10
        while client.app.state.fields_pool.busy == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        r = client.post("/api/fields", json={"scenario": tiny()})
        assert r.status_code == 503, r.text
        assert r.headers["retry-after"] == "2"
        assert "AUV_FIELDS_CONCURRENCY" in r.json()["detail"]
        t.join(timeout=120)
        assert first["r"].status_code == 200
        assert first["r"].json()["grid"]["shape"] == [221, 221]
        # the slot is free again once the first is answered
        assert client.post("/api/fields", json={"scenario": tiny()}).status_code == 200


def test_a_file_in_the_working_directory_does_not_shadow_a_bundled_scenario(tmp_path,
                                                                            monkeypatch):
    (tmp_path / "convergence").write_text(json.dumps(tiny(name="impostor")))
    monkeypatch.chdir(tmp_path)
    _load.cache_clear()
    settings = test_settings(tmp_path / "data", max_grid_cells=250_000, max_sim_time=3600.0)
    with TestClient(create_app(settings)) as client:
        r = client.get("/api/scenarios/convergence")
        assert r.status_code == 200 and r.json()["name"] == "convergence"
        r = client.post("/api/jobs", json={"scenario": "convergence", "seeds": [0]})
        assert r.status_code == 202, r.text
        r = r.json()
        run = client.get(f"/api/jobs/{r['id']}/runs/0").json()
        assert run["scenario"]["name"] == "convergence"
        client.delete(f"/api/jobs/{r['id']}")


def test_a_foreign_host_header_gets_421(tmp_path):
    with TestClient(create_app(test_settings(tmp_path))) as client:
        r = client.get("/api/health", headers={"host": "evil.example"})
        assert r.status_code == 421
        assert r.json()["errors"][0]["field"] == "header.host"
        for host in ("localhost:8000", "127.0.0.1:8000", "[::1]:8000", "testserver"):
            assert client.get("/api/health", headers={"host": host}).status_code == 200, host


def test_allowed_hosts_and_the_bound_address_are_accepted():
    assert accepted_hosts("127.0.0.1") >= {"localhost", "127.0.0.1", "::1"}
    assert "evil.example" not in accepted_hosts("127.0.0.1")
    wide = accepted_hosts("0.0.0.0", "sandbox.lab.example, Other.Example")
    assert {socket.gethostname().lower(), "sandbox.lab.example", "other.example"} <= wide
    assert accepted_hosts("127.0.0.1", "*") is None
    assert host_name("Example.ORG:80") == "example.org" and host_name("[::1]:8000") == "::1"


def test_with_a_token_jobs_are_created_and_cancelled_only_with_it(tmp_path):
    settings = test_settings(tmp_path, api_token="s3cret")
    with TestClient(create_app(settings)) as client:
        body = {"scenario": tiny(simulation={"max_time": 5.0}), "seeds": [0, 1, 2]}
        r = client.post("/api/jobs", json=body)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert r.json()["errors"][0]["field"] == "header.authorization"
        assert client.post("/api/jobs", json=body,
                           headers={"authorization": "Bearer wrong"}).status_code == 401
        r = client.post("/api/jobs", json=body, headers={"authorization": "Bearer s3cret"})
        assert r.status_code == 202
        job = r.json()["id"]
        assert client.get(f"/api/jobs/{job}").status_code == 200  # reading stays open
        assert client.delete(f"/api/jobs/{job}").status_code == 401
        assert client.delete(f"/api/jobs/{job}",
                             headers={"authorization": "Bearer s3cret"}).status_code in (200, 409)


def test_startup_says_when_the_token_is_off_beyond_loopback(tmp_path, caplog):
    settings = test_settings(tmp_path, host="0.0.0.0")
    with caplog.at_level(logging.WARNING, logger="server"), \
            TestClient(create_app(settings)):
        pass
    assert any("AUV_API_TOKEN is not set" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="server"), \
            TestClient(create_app(test_settings(tmp_path))):
        pass
    assert not any("AUV_API_TOKEN" in r.getMessage() for r in caplog.records)
