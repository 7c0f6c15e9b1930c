"""The live view's "Send to REST": the in-process job service obeys the token rule like
any client, and the tab's status follows the job to its end and its results."""

from __future__ import annotations

import threading

import pytest
from fastapi.testclient import TestClient

from planner.contract.scenario import parse_scenario
from server.api.problems import ProblemError
from server.app import create_app
from server.live.app import job_submitter
from server.live.rest_jobs import job_markdown, watch
from server.session.session import Session
from tests.helpers.rest import test_settings, tiny


@pytest.fixture
def session():
    s = Session(parse_scenario(tiny()))
    s.runs.set_compare(["mpc-dc"])
    yield s
    s.close()


def _follow(jobs, job_id) -> list[dict]:
    seen, done = [], threading.Event()

    def on_change(job):
        seen.append(job)
        if job["status"] in ("succeeded", "failed", "cancelled", "unknown"):
            done.set()

    watch(jobs.status, job_id, on_change, lambda: False, period_s=0.05)
    assert done.wait(120.0)
    return seen


def test_with_a_token_the_tab_must_give_it(tmp_path, session):
    app = create_app(test_settings(tmp_path, api_token="s3cret"))
    with TestClient(app):
        jobs = job_submitter(app)
        assert jobs.needs_token
        for token in (None, "wrong"):
            with pytest.raises(ProblemError) as exc:
                jobs(session.job_request(), token)
            assert exc.value.status == 401
        assert app.state.store.list_jobs(10, 0)[1] == 0  # nothing was created
        job = jobs(session.job_request(), "s3cret")
        assert job["status"] in ("queued", "running", "succeeded")


def test_the_status_follows_the_job_to_its_results(tmp_path, session):
    app = create_app(test_settings(tmp_path))
    with TestClient(app):
        jobs = job_submitter(app)
        assert not jobs.needs_token
        job = jobs(session.job_request())
        seen = _follow(jobs, job["id"])
        last = seen[-1]
        assert last["status"] == "succeeded" and last["progress"]["done"] == 2
        md = job_markdown(last, "http://192.0.2.2:8000")
        assert "**succeeded** (2/2 runs done)" in md
        rows = [line for line in md.splitlines() if line.startswith("| ")][2:]
        assert sorted(r.split(" | ")[1] for r in rows) == ["mpc-dc", "mpc-fmcbf"]
        assert all(" reached " in r for r in rows)
        assert f"(http://192.0.2.2:8000/api/jobs/{job['id']}/results)" in md
        assert f"(http://192.0.2.2:8000/api/jobs/{job['id']}/results?format=csv)" in md
        first = job_markdown(seen[0], "http://h:8000")
        if seen[0]["status"] != "succeeded":  # while it runs: the status and its link
            assert "runs done). [status](http://h:8000/api/jobs/" in first
