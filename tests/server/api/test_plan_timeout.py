"""A POST /api/plan that times out frees its worker: job runs queued behind it are not
kept waiting for a run nobody will read."""

from __future__ import annotations

import time

from fastapi.testclient import TestClient

from server.app import create_app
from tests.helpers.rest import test_settings, tiny, wait_job

WALLED = tiny(
    obstacles=[{"kind": "polygon", "points": [[0, 9], [20, 9], [20, 11], [0, 11]]}],
    simulation={"max_time": 3000.0},
)  # the goal is walled off: the run goes on to max_time (about 20 s of work)


def test_timed_out_plan_releases_the_worker(tmp_path):
    settings = test_settings(tmp_path, plan_timeout_s=0.5, workers=1,
                             plan_max_sim_time=3600.0, max_sim_time=3600.0)
    with TestClient(create_app(settings)) as client:
        resp = client.post("/api/plan", json=WALLED)
        assert resp.status_code == 504 and resp.json()["type"].endswith("use-a-job")
        t0 = time.monotonic()
        job = client.post("/api/jobs", json={"runs": [tiny()]}).json()
        done = wait_job(client, job["id"], timeout=60)
        assert done["status"] == "succeeded"
        assert time.monotonic() - t0 < 8  # not queued behind the abandoned plan
