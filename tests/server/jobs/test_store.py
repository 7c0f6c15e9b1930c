"""The SQLite store on its own: run-by-run writes and recovery after a crash."""

from __future__ import annotations

from server.jobs.store import RunSpec, Store
from tests.helpers.rest import tiny


def _job(store: Store, n: int = 3) -> str:
    job_id, created = store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, i) for i in range(n)],
                                       {"form": "runs"})
    assert created
    return job_id


def test_finished_runs_survive_and_running_ones_are_requeued(tmp_path):
    store = Store(tmp_path / "jobs.sqlite3")
    job_id = _job(store)
    claimed = store.claim_runs(2)
    store.finish_run(job_id, claimed[0][1], {"metrics": {"reached": True}, "trajectory": {}})
    # the server dies here; a new process opens the same file
    store = Store(tmp_path / "jobs.sqlite3")
    assert store.recover(max_attempts=2) == {"interrupted_runs": 1, "open_jobs": 1}
    runs = store.runs(job_id)
    assert [r["status"] for r in runs] == ["succeeded", "queued", "queued"]
    assert runs[0]["metrics"] == {"reached": True}
    assert "interrupted" in runs[1]["note"]
    assert store.get_job(job_id)["status"] == "running"


def test_a_run_interrupted_too_often_fails_the_job_with_a_reason(tmp_path):
    store = Store(tmp_path / "jobs.sqlite3")
    job_id = _job(store, 1)
    for _ in range(2):
        assert store.claim_runs(1)
        store.recover(max_attempts=2)
    job = store.get_job(job_id)
    assert job["status"] == "failed"
    assert "interrupted" in job["error"] and "2 attempts" in job["error"]


def test_run_errors_fail_the_job_naming_the_run(tmp_path):
    store = Store(tmp_path / "jobs.sqlite3")
    job_id = _job(store, 2)
    for jid, idx, _ in store.claim_runs(2):
        store.finish_run(jid, idx, {"error": "boom"} if idx else
                         {"metrics": {}, "trajectory": {}})
    job = store.get_job(job_id)
    assert job["status"] == "failed" and job["error"].startswith("1 of 2 runs failed")
    assert "runs[1]: boom" in job["error"]


def test_a_run_handed_back_after_its_job_was_cancelled_is_cancelled_not_queued(tmp_path):
    store = Store(tmp_path / "jobs.sqlite3")
    job_id = _job(store, 2)
    (jid, idx, _), = store.claim_runs(1)
    store.cancel_job(job_id)
    store.requeue_run(jid, idx, "worker pool restarted", count_attempt=False, max_attempts=2)
    assert [r["status"] for r in store.runs(job_id)] == ["cancelled", "cancelled"]
    assert store.claim_runs(5) == []
