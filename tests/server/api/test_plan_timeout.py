"""A POST /api/plan that times out frees its worker: job runs queued behind it are not
kept waiting for a run nobody will read."""

from __future__ import annotations

import threading
import time

import psutil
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
        executor = client.app.state.executor
        answers: dict = {}
        plan = threading.Thread(target=lambda: answers.update(
            plan=client.post("/api/plan", json=WALLED)))
        plan.start()
        deadline = time.monotonic() + 30
        while not executor.pids():  # the worker the plan runs on
            assert time.monotonic() < deadline
            time.sleep(0.01)
        busy = [psutil.Process(pid) for pid in executor.pids()]
        plan.join(timeout=60)
        resp = answers["plan"]
        assert resp.status_code == 504 and resp.json()["type"].endswith("use-a-job")
        gone, alive = psutil.wait_procs(busy, timeout=30)
        assert not alive  # stopped, not left to run the abandoned plan for ~20 s
        job = client.post("/api/jobs", json={"runs": [tiny()]}).json()
        done = wait_job(client, job["id"], timeout=60)
        assert done["status"] == "succeeded"
        assert executor.pids() and not set(executor.pids()) & {p.pid for p in busy}
