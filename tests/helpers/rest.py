"""The REST API tests' helpers and fixtures: tiny scenarios, an app per module on a tmp data
folder (TestClient with its lifespan), and real server processes on loopback."""

from __future__ import annotations

import copy
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from fastapi.testclient import TestClient

    from server.settings import Settings

TINY: dict[str, Any] = {
    "format": 1,
    "name": "tiny",
    "map": {"width": 20.0, "height": 20.0, "resolution": 1.0},
    "start": {"x": 2.0, "y": 2.0, "heading": 0.785},
    "goal": {"x": 17.0, "y": 17.0, "tolerance": 1.0},
    "obstacles": [{"kind": "circle", "center": [10.0, 10.0], "radius": 2.0}],
    "simulation": {"max_time": 30.0},
}

TERMINAL = ("succeeded", "failed", "cancelled")


def tiny(**changes: Any) -> dict[str, Any]:
    """A 20 x 20 m scenario at 1 m resolution that runs in ~0.2 s."""
    sc = copy.deepcopy(TINY)
    sc.update(changes)
    return sc


def test_settings(data_dir: Path, **overrides: Any) -> Settings:
    base = dict(data_dir=data_dir, allowed_hosts="testserver", workers=1, max_runs_per_job=50,
                plan_max_sim_time=60.0,
                plan_max_grid_cells=2000, max_grid_cells=20_000, fields_max_grid_cells=50_000,
                max_sim_time=120.0, max_request_bytes=256 * 1024)
    base.update(overrides)
    from server.settings import Settings  # on first use: the library's tests collect

    return Settings(**base)  # without importing the server


test_settings.__test__ = False  # a helper, not a test


def wait_job(client, job_id: str, timeout: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["status"] in TERMINAL:
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s: {job}")
        time.sleep(0.1)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("auv-data")


@pytest.fixture(scope="module")
def settings(data_dir: Path) -> Settings:
    return test_settings(data_dir)


@pytest.fixture(scope="module")
def client(settings: Settings) -> Iterator[TestClient]:
    from fastapi.testclient import TestClient

    from server.app import create_app

    with TestClient(create_app(settings)) as c:
        yield c


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    """`auv-sandbox api` as a child process on 127.0.0.1; always stopped by its owner."""

    def __init__(self, data_dir: Path, port: int | None = None, **env: str):
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data_dir = data_dir
        self.env = {**os.environ, "AUV_DATA_DIR": str(data_dir), "AUV_WORKERS": "1",
                    "AUV_MAX_SIM_TIME": "120", **env}
        self.proc: subprocess.Popen | None = None
        self.log = data_dir / f"server-{self.port}.log"

    def start(self, timeout: float = 30.0) -> ServerProcess:
        import httpx

        out = open(self.log, "ab")  # noqa: SIM115 (kept open for the child)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "planner", "api", "--host", "127.0.0.1",
             "--port", str(self.port), "--log-level", "warning"],
            env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited {self.proc.returncode}: "
                                     f"{self.log.read_text()[-2000:]}")
            try:
                if httpx.get(self.url + "/api/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise AssertionError(f"server did not start: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        """SIGKILL the server process only (its workers notice and exit by themselves)."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        try:  # anything left in its session (orphaned workers)
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.proc = None


@pytest.fixture
def server_factory(tmp_path: Path):
    started: list[ServerProcess] = []

    def make(data_dir: Path | None = None, **env: str) -> ServerProcess:
        srv = ServerProcess(data_dir or tmp_path, **env)
        started.append(srv)
        return srv

    yield make
    for srv in started:
        srv.stop()
