"""What docs/api.md promises of the job runner: at most one run per worker in flight, a
run longer than AUV_RUN_TIMEOUT_S failed as timed out, the others carried on, and a
stopped server's runs in flight queued again without counting a try."""

from __future__ import annotations

import sqlite3
import time

from fastapi.testclient import TestClient

from server.app import create_app
from tests.helpers.rest import TERMINAL, test_settings, tiny, wait_job

WALLED = tiny(
    obstacles=[{"kind": "polygon", "points": [[0, 9], [20, 9], [20, 11], [0, 11]]}],
    simulation={"max_time": 19000.0},
)  # the goal is walled off: the run goes on to max_time (48 s of work on an idle machine,
# 3,000 s took 7.6 s: too near the 8 s timeout below)


def test_at_most_one_run_per_worker_is_in_flight(client):
    job_id = client.post("/api/jobs", json={"scenario": tiny(), "seeds": list(range(6))}
                         ).json()["id"]
    seen, deadline = [], time.monotonic() + 120
    while client.get(f"/api/jobs/{job_id}").json()["status"] not in TERMINAL:
        assert time.monotonic() < deadline
        seen.append(client.get("/api/health").json()["runs_in_flight"])
    assert max(seen) == 1  # the module's app has one worker: a plan waits for one run


def test_a_run_over_the_run_timeout_fails_as_timed_out_and_the_rest_run(tmp_path):
    # the timeout also covers a restarted pool's start-up: generous for the tiny run, and
    # far below the walled run's ~48 s
    settings = test_settings(tmp_path, run_timeout_s=8.0, max_sim_time=36000.0)
    with TestClient(create_app(settings)) as client:
        job = wait_job(client, client.post("/api/jobs", json={"runs": [WALLED, tiny()]}
                                           ).json()["id"], timeout=120)
        assert job["status"] == "failed" and "timed out" in job["error"]
        first, second = job["results"]
        assert first["status"] == "failed" and "run_timeout_s=8" in first["error"]
        assert second["status"] == "succeeded", (second["error"], second["note"])


def test_a_stopped_server_queues_its_runs_in_flight_again_without_counting_a_try(tmp_path):
    # one try allowed: had the stop counted one, the run would have failed
    settings = test_settings(tmp_path, max_sim_time=36000.0, max_run_attempts=1)
    with TestClient(create_app(settings)) as client:
        job_id = client.post("/api/jobs", json={"runs": [WALLED]}).json()["id"]
        deadline = time.monotonic() + 120
        while client.get("/api/health").json()["runs_in_flight"] == 0:
            assert time.monotonic() < deadline, "the run was never dispatched"
            time.sleep(0.02)
    # the lifespan's shutdown ran (as on Ctrl-C or SIGTERM); the walled run was in flight
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as db:
        (status, attempts, note), = db.execute(
            "SELECT status, attempts, note FROM runs WHERE job_id=?", (job_id,)).fetchall()
    assert (status, attempts) == ("queued", 0) and "stopped" in note
    with TestClient(create_app(settings)) as client:
        job = client.get(f"/api/jobs/{job_id}").json()
        assert job["status"] in ("queued", "running") and job["progress"]["failed"] == 0
