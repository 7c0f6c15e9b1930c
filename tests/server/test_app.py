"""The app factory's contract with the live view, settings, and the data-folder lock."""

from __future__ import annotations

from contextlib import asynccontextmanager

import pytest
from fastapi.testclient import TestClient

from server.app import DataDirInUse, create_app
from server.settings import Settings, default_data_dir
from tests.helpers.rest import test_settings


def test_lifespan_hooks_run_inside_the_api_lifespan(tmp_path):
    events = []

    @asynccontextmanager
    async def hook(app):
        events.append(("enter", app.state.store is not None, app.state.runner is not None))
        yield
        events.append(("exit", app.state.runner._thread.is_alive()))

    app = create_app(test_settings(tmp_path), lifespan_hooks=[hook])
    with TestClient(app) as c:
        assert c.get("/api/health").json()["status"] == "ok"
    assert events == [("enter", True, True), ("exit", True)]


def test_nothing_is_registered_at_root(tmp_path):
    app = create_app(test_settings(tmp_path))
    assert not [r for r in app.routes if getattr(r, "path", None) == "/"]
    with TestClient(app) as c:
        assert c.get("/").status_code == 404
        assert c.get("/docs").status_code == 200
        assert "/api/jobs" in c.get("/openapi.json").json()["paths"]


def test_settings_read_auv_env(monkeypatch, tmp_path):
    monkeypatch.setenv("AUV_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("AUV_MAX_OBSTACLES", "7")
    monkeypatch.setenv("AUV_DASK_SCHEDULER", "tcp://127.0.0.1:1")
    s = Settings()
    assert s.data_dir == tmp_path and s.max_obstacles == 7
    assert s.dask_scheduler == "tcp://127.0.0.1:1" and s.db_path == tmp_path / "jobs.sqlite3"


def test_default_data_dir_is_the_user_data_dir(monkeypatch):
    monkeypatch.delenv("AUV_DATA_DIR", raising=False)
    assert Settings().data_dir == default_data_dir()
    assert "auv-sandbox" in str(default_data_dir())


def test_one_server_per_data_dir(tmp_path):
    with TestClient(create_app(test_settings(tmp_path))):
        with pytest.raises(DataDirInUse):
            with TestClient(create_app(test_settings(tmp_path))):
                pass


def test_limits_and_planners(tmp_path):
    with TestClient(create_app(test_settings(tmp_path, max_obstacles=3))) as c:
        assert c.get("/api/limits").json()["max_obstacles"] == 3
        names = [p["name"] for p in c.get("/api/planners").json()["items"]]
        assert "mpc-fmcbf" in names
        gamma = next(p for p in c.get("/api/planners").json()["items"]
                     if p["name"] == "mpc-fmcbf")["params"]["gamma"]
        assert gamma == pytest.approx(0.035)
