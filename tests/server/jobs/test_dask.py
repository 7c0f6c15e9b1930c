"""The same job on a Dask LocalCluster gives the same numbers as the local pool."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from planner.sim.run import deterministic
from server.app import create_app
from tests.helpers.rest import test_settings, tiny, wait_job

distributed = pytest.importorskip("distributed")

# Timings differ from run to run (planner.sim.run.TIMING_KEYS); everything else must be equal.
BODY = {"scenario": tiny(), "sweep": {"gamma": [0.035, 0.15]}, "seeds": [0, 1]}


def _results(settings) -> tuple[list[dict], list[dict], dict]:
    with TestClient(create_app(settings)) as c:
        job = wait_job(c, c.post("/api/jobs", json=BODY).json()["id"], timeout=120)
        assert job["status"] == "succeeded", job
        metrics = [deterministic(r["metrics"]) for r in job["results"]]
        trajs = [c.get(f"/api/jobs/{job['id']}/runs/{r['index']}").json()["trajectory"]
                 for r in job["results"]]
        return metrics, trajs, c.get("/api/health").json()["executor"]


def test_dask_local_cluster_matches_local_pool(tmp_path):
    local, local_traj, ex = _results(test_settings(tmp_path / "local"))
    assert ex["kind"] == "local"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None, protocol="tcp",
                                  host="127.0.0.1") as cluster:
        settings = test_settings(tmp_path / "dask", dask_scheduler=cluster.scheduler_address)
        remote, remote_traj, ex = _results(settings)
    assert ex["kind"] == "dask" and ex["workers"] == 2
    assert remote == local
    assert remote_traj == local_traj
