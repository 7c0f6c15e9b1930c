"""The live view's "send to the REST API as a batch job": the body a session builds is
accepted by the job API and runs the same world with the session's planners."""

from __future__ import annotations

from fastapi.testclient import TestClient

from planner.contract.scenario import parse_scenario
from server.app import create_app
from server.session.session import Session
from tests.helpers.rest import test_settings, tiny, wait_job


def test_a_session_world_runs_as_a_rest_job(tmp_path):
    session = Session(parse_scenario(tiny()))
    try:
        session.runs.set_compare(["mpc-dc"])
        body = session.job_request()
        assert body["planners"] == ["mpc-fmcbf", "mpc-dc"]
        with TestClient(create_app(test_settings(tmp_path))) as client:
            resp = client.post("/api/jobs", json=body)
            assert resp.status_code == 202, resp.text
            job = wait_job(client, resp.json()["id"])
            assert job["status"] == "succeeded", job
            results = client.get(f"/api/jobs/{job['id']}/results").json()
            rows = results["runs"]
            assert sorted(r["planner"] for r in rows) == ["mpc-dc", "mpc-fmcbf"]
            assert all(r["metrics"]["reached"] for r in rows)
    finally:
        session.close()


def test_send_to_rest_queues_the_job_in_process(tmp_path):
    """The live view's button calls the POST /api/jobs handler in-process (no HTTP, no
    httpx): the job runs, and a refused body raises the handler's 4xx problem."""
    import pytest

    from server.api.problems import ProblemError
    from server.live.app import job_submitter

    session = Session(parse_scenario(tiny()))
    try:
        app = create_app(test_settings(tmp_path))
        with TestClient(app) as client:
            submit = job_submitter(app)
            job = submit(session.job_request())
            assert job["status"] in ("queued", "running", "succeeded")
            done = wait_job(client, job["id"])
            assert done["status"] == "succeeded", done
            body = session.job_request()
            body["scenario"]["simulation"]["max_time"] = 1000.0  # above AUV_MAX_SIM_TIME (120)
            with pytest.raises(ProblemError) as exc:
                submit(body)
            assert 400 <= exc.value.status < 500
    finally:
        session.close()
