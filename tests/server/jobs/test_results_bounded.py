"""Results bounded like inputs (issue 20, points 3 and 4): a run's trajectory is read a
page at a time, a job's results are estimated and capped at submission, and what one run
may store is bounded."""

from __future__ import annotations

import sqlite3

from fastapi.testclient import TestClient

from server.app import create_app
from server.jobs.records import estimate_bytes
from server.jobs.store import RunSpec, Store
from tests.helpers.rest import test_settings, tiny, wait_job

KEYS = ("t", "x", "y", "heading", "u", "r")


def _long_result(n: int) -> dict:
    return {"metrics": {"reached": False, "collided": False, "min_clearance": 1.0,
                        "path_length": 1.0, "travel_time": n / 100, "steps": n,
                        "step_time_ms": {"median": 1.0, "p95": 1.0, "max": 1.0},
                        "infeasible_steps": 0, "planner": "mpc-fmcbf"},
            "trajectory": {k: [i / 100 + j for i in range(n)] for j, k in enumerate(KEYS)}}


def _stored_run(data_dir, n: int, **store_kw) -> str:
    store = Store(data_dir / "jobs.sqlite3", **store_kw)
    job_id, _ = store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, 0)], {"form": "runs"})
    (jid, idx, _), = store.claim_runs(1)
    store.finish_run(jid, idx, _long_result(n))
    store.close()
    return job_id


def test_a_long_trajectory_is_read_a_small_page_at_a_time(tmp_path):
    job_id = _stored_run(tmp_path, 10_000)
    with TestClient(create_app(test_settings(tmp_path))) as client:
        r = client.get(f"/api/jobs/{job_id}/runs/0")
        assert r.status_code == 200, r.text
        body = r.json()
        assert len(body["trajectory"]["t"]) == 2000  # the default page, not 10,000 samples
        page = body["trajectory_page"]
        assert page == {"offset": 0, "limit": 2000, "samples": 10_000, "stride": 1,
                        "recorded": 10_000, "next": f"/api/jobs/{job_id}/runs/0?offset=2000"
                                                    "&limit=2000"}
        assert body["metrics"]["steps"] == 10_000 and body["scenario"]["name"] == "tiny"
        x: list[float] = []
        url = f"/api/jobs/{job_id}/runs/0?limit=3000"
        while url:  # following `next` gives the whole trajectory, in order
            body = client.get(url).json()
            x += body["trajectory"]["x"]
            url = body["trajectory_page"]["next"]
        assert x == [i / 100 + 1 for i in range(10_000)]
        r = client.get(f"/api/jobs/{job_id}/runs/0?limit=20001")
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "limit"


def test_what_one_run_may_store_is_bounded(tmp_path):
    cap = 64 * 1024
    job_id = _stored_run(tmp_path, 10_000, max_run_bytes=cap)  # 480 kB of trajectory
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as db:
        stored, = db.execute("SELECT (SELECT sum(length(data)) FROM traj_chunks) + "
                             "length(metrics) FROM runs").fetchone()
    assert stored <= cap
    store = Store(tmp_path / "jobs.sqlite3")
    run = store.run(job_id, 0)
    t, info = run["trajectory"]["t"], run["page"]
    assert info["recorded"] == 10_000 and info["stride"] == 8 and info["samples"] == len(t)
    assert t[0] == 0.0 and t[1] == 0.08 and t[-1] == 99.99  # every 8th, and the last
    store.close()


def test_a_job_whose_results_could_be_too_large_is_413_naming_the_limit(tmp_path):
    # tiny with a planner step of 0.01 s: 30 s = 3,002 samples of 48 bytes, 148 kB a run
    fine = tiny(planner={"name": "mpc-fmcbf", "params": {"dt": 0.01}})
    settings = test_settings(tmp_path, max_job_result_bytes=2 * 2**20)
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/jobs", json={"scenario": fine, "seeds": list(range(20))})
        assert r.status_code == 413, r.text
        body = r.json()
        assert body["type"].endswith("/job-too-large") and body["errors"][0]["field"] == \
            "scenario"
        assert "AUV_MAX_JOB_RESULT_BYTES" in body["detail"] and "2 MiB" in body["detail"]
        assert client.get("/api/jobs").json()["total"] == 0
        # the default step (0.1 s) records a tenth of that: the same 20 runs fit
        r = client.post("/api/jobs", json={"scenario": tiny(), "seeds": list(range(20))})
        assert r.status_code == 202, r.text
        client.delete(f"/api/jobs/{r.json()['id']}")
        # and the estimate bounds what a run stores
        r = client.post("/api/jobs", json={"scenario": fine})
        job = wait_job(client, r.json()["id"], timeout=120)
        assert job["status"] == "succeeded", job
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as db:
        (stored,), = db.execute(
            "SELECT (SELECT sum(length(data)) FROM traj_chunks c WHERE c.job_id=r.job_id) + "
            "length(metrics) FROM runs r WHERE job_id=?", (job["id"],)).fetchall()
    assert 0 < stored <= estimate_bytes(30.0, 0.01)
