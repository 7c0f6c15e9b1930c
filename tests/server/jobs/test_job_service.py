"""The job service called in-process (as the live view does): the same checks and the
same job as POST /api/jobs, without HTTP."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.api.models import JobCreate
from server.api.problems import ProblemError
from server.api.routes.jobs import submit_job
from server.app import create_app
from tests.helpers.rest import test_settings, tiny, wait_job


def test_submit_job_in_process_runs_the_job_and_checks_like_the_api(tmp_path):
    settings = test_settings(tmp_path)
    with TestClient(create_app(settings)) as client:
        state = client.app.state
        body = JobCreate.model_validate({"scenario": tiny(simulation={"max_time": 5.0}),
                                         "seeds": [0, 1], "label": "from the live view"})
        job_id, created = submit_job(body, state.store, state.runner, settings)
        assert created
        job = wait_job(client, job_id)  # the same job the REST API shows
        assert job["status"] == "succeeded" and job["label"] == "from the live view"
        assert job["progress"]["total"] == 2
        with pytest.raises(ProblemError) as exc:
            submit_job(JobCreate.model_validate({"runs": [tiny(map={
                "width": 300.0, "height": 300.0, "resolution": 1.0})]}),
                state.store, state.runner, settings)
        assert exc.value.status == 422
        assert exc.value.errors[0].field == "runs[0].map.resolution"
