"""The job store under contention, amplification and damage (issue 10, points 1, 2, 7)."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import threading
import time

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.jobs.preflight import problems
from server.jobs.runner import JobRunner
from server.jobs.store import RunSpec, Store, StoreBusy, StoreDamaged, check_file
from tests.helpers.rest import free_port, test_settings, tiny


def _claimed_job(store: Store, n: int) -> tuple[str, list]:
    job_id, _ = store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, i) for i in range(n)],
                                 {"form": "runs"})
    return job_id, store.claim_runs(n)


def test_runs_finish_while_a_large_submission_is_being_written(tmp_path):
    # one writer: the finishing runs queue behind the big write instead of contending
    # with it for SQLite's lock ("database is locked")
    store = Store(tmp_path / "jobs.sqlite3", busy_timeout_s=5.0)
    job_id, claimed = _claimed_job(store, 30)
    big = [RunSpec(tiny(name=f"big-{i}", metadata={"blob": "x" * 100_000}), "mpc-fmcbf", {}, 0)
           for i in range(150)]  # 150 distinct 100 kB scenarios: a 15 MB transaction
    errors: list[BaseException] = []

    def submit() -> None:
        try:
            store.create_job(big, {"form": "runs"})
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    t = threading.Thread(target=submit)
    t.start()
    for jid, idx, _ in claimed:
        store.finish_run(jid, idx, {"metrics": {"reached": True}, "trajectory": {}})
    t.join(timeout=120)
    assert not errors
    assert store.get_job(job_id)["status"] == "succeeded"
    assert store.list_jobs(10, 0)[1] == 2


def _outside_lock(path):
    """Another program holding the store's write lock (`BEGIN EXCLUSIVE`)."""
    other = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
    other.execute("BEGIN EXCLUSIVE")
    return other


def _answer(fn, bound: float = 10.0):
    """fn() in a thread: its result or exception, or an AssertionError if it hangs."""
    out: dict = {}

    def call() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:  # noqa: BLE001
            out["error"] = exc

    t = threading.Thread(target=call, daemon=True)
    t.start()
    t.join(timeout=bound)
    assert not t.is_alive(), f"no answer within {bound} s"
    return out


def test_a_write_gives_up_while_a_lock_is_held_from_outside_and_writes_nothing(tmp_path):
    """Point 5 of issue 20: within its wait (here 0.3 s), not 8 busy timeouts and their
    back-off; the write is dropped, never applied later."""
    path = tmp_path / "jobs.sqlite3"
    store = Store(path, busy_timeout_s=0.3)
    other = _outside_lock(path)
    out = _answer(lambda: store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, 0)],
                                           {"form": "runs"}), bound=3.0)
    assert isinstance(out.get("error"), StoreBusy), out
    assert store.list_jobs(10, 0)[1] == 0  # reads go on meanwhile
    other.execute("COMMIT")
    other.close()
    # writes are done in order: had the refused one been kept, it would land before this
    store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, 0)], {"form": "runs"})
    assert store.list_jobs(10, 0)[1] == 1


def test_post_and_delete_answer_503_busy_while_a_lock_is_held_from_outside(tmp_path):
    with TestClient(create_app(test_settings(tmp_path, store_wait_s=0.3))) as client:
        job_id = client.post("/api/jobs", json={"runs": [tiny()] * 2}).json()["id"]
        client.delete(f"/api/jobs/{job_id}")
        other = _outside_lock(tmp_path / "jobs.sqlite3")
        try:
            post = _answer(lambda: client.post("/api/jobs", json={"runs": [tiny()]}), 5.0)
            delete = _answer(lambda: client.delete(f"/api/jobs/{job_id}"), 5.0)
            for r in (post["value"], delete["value"]):
                assert r.status_code == 503, r.text
                assert r.headers["retry-after"] == "5"
                assert r.json()["type"].endswith("/store-busy")
                assert r.json()["errors"][0]["field"] == "(store)"
            assert client.get("/api/jobs").json()["total"] == 1  # reads are answered
            assert client.get("/api/health").json()["store"]["state"] == "ok"
        finally:
            other.execute("COMMIT")
            other.close()
        assert client.post("/api/jobs", json={"runs": [tiny()]}).status_code == 202
        assert client.get("/api/jobs").json()["total"] == 2


def test_the_runner_keeps_a_result_the_store_could_not_take_and_writes_it_later(tmp_path,
                                                                                monkeypatch):
    store = Store(tmp_path / "jobs.sqlite3")
    job_id, claimed = _claimed_job(store, 1)
    runner = JobRunner(store, executor=None, settings=test_settings(tmp_path))  # type: ignore[arg-type]
    real = store.finish_run
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise sqlite3.OperationalError("database is locked")
        return real(*args, **kwargs)

    monkeypatch.setattr(store, "finish_run", flaky)
    runner._save((job_id, 0), {"metrics": {"reached": True}, "trajectory": {}})
    assert store.get_job(job_id)["status"] == "running"  # not written yet, not lost
    runner._flush_unsaved()
    assert store.get_job(job_id)["status"] == "succeeded"


def test_a_thousand_runs_of_one_scenario_store_it_once(tmp_path):
    store = Store(tmp_path / "jobs.sqlite3")
    scenario = tiny(metadata={"blob": "x" * 200_000})  # 200 kB
    job_id, _ = store.create_job([RunSpec(scenario, "mpc-fmcbf", {}, s) for s in range(1000)],
                                 {"form": "sweep"})
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as db:
        assert db.execute("SELECT count(*) FROM scenarios").fetchone()[0] == 1
    size = sum(p.stat().st_size for p in tmp_path.glob("jobs.sqlite3*"))
    assert size < 5_000_000, size  # once per run it was 200 MB
    (jid, idx, payload), = store.claim_runs(1)
    assert payload["scenario"]["simulation"]["seed"] == 0
    assert store.run(job_id, 999)["scenario"]["simulation"]["seed"] == 999


def test_a_job_over_the_work_cap_is_413_naming_the_limit(tmp_path):
    settings = test_settings(tmp_path, max_runs_per_job=1000, max_job_bytes=1_000_000,
                             max_request_bytes=2_000_000)
    with TestClient(create_app(settings)) as client:
        body = {"scenario": tiny(metadata={"blob": "x" * 20_000}), "seeds": list(range(100))}
        r = client.post("/api/jobs", json=body)
        assert r.status_code == 413, r.text
        err = r.json()["errors"][0]
        assert err["field"] == "scenario" and "AUV_MAX_JOB_BYTES" in err["message"]
        assert client.get("/api/jobs").json()["total"] == 0
        r = client.post("/api/jobs", json={**body, "seeds": list(range(10))})
        assert r.status_code == 202, r.text


def _damaged_copy(tmp_path) -> None:
    store = Store(tmp_path / "jobs.sqlite3")
    store.create_job([RunSpec(tiny(metadata={"blob": "y" * 50_000}), "mpc-fmcbf", {}, i)
                      for i in range(50)], {"form": "runs"})
    store.close()
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as db:
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    path = tmp_path / "jobs.sqlite3"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # the tail pages are gone


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_damaged_store_is_found_at_start_naming_the_file_and_what_to_do(tmp_path, damage):
    path = tmp_path / "jobs.sqlite3"
    if damage == "garbage":
        path.write_bytes(b"this is not a database" * 100)
    else:
        _damaged_copy(tmp_path)
    with pytest.raises(StoreDamaged) as exc:
        check_file(path)
    assert str(path) in str(exc.value) and "move the file aside" in str(exc.value)
    (line,) = [p for p in problems(test_settings(tmp_path), "127.0.0.1", free_port())
               if "damaged" in p]
    assert str(path) in line


def test_the_api_command_exits_2_on_a_damaged_store(tmp_path):
    (tmp_path / "jobs.sqlite3").write_bytes(b"garbage" * 1000)
    out = subprocess.run([sys.executable, "-m", "planner", "api", "--port", str(free_port()),
                          "--data-dir", str(tmp_path)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2, out
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and str(tmp_path / "jobs.sqlite3") in lines[0]


def test_health_reports_the_store_and_no_file_path(tmp_path):
    with TestClient(create_app(test_settings(tmp_path))) as client:
        body = client.get("/api/health").json()
        assert body["status"] == "ok" and body["store"]["state"] == "ok"
        assert str(tmp_path) not in client.get("/api/health").text
        client.app.state.store.note_error(sqlite3.DatabaseError("database disk image is "
                                                                "malformed"))
        body = client.get("/api/health").json()
        assert body["status"] == "degraded" and body["store"]["state"] == "damaged"
        assert "malformed" in body["store"]["detail"]


def test_a_store_error_while_serving_is_a_503_problem(tmp_path, monkeypatch):
    with TestClient(create_app(test_settings(tmp_path))) as client:
        store = client.app.state.store

        def broken(*a, **k):
            raise sqlite3.DatabaseError("database disk image is malformed")

        monkeypatch.setattr(store, "list_jobs", broken)
        r = client.get("/api/jobs")
        assert r.status_code == 503 and r.headers["content-type"] == "application/problem+json"
        assert "damaged" in r.json()["detail"]
        assert client.get("/api/health").json()["store"]["state"] == "damaged"


def test_a_version_1_store_is_migrated_with_its_runs(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    with sqlite3.connect(path) as db:
        db.executescript("""
        CREATE TABLE jobs (id TEXT PRIMARY KEY, label TEXT, status TEXT NOT NULL,
          total INTEGER NOT NULL, error TEXT, request TEXT NOT NULL,
          idempotency_key TEXT UNIQUE, body_hash TEXT, created_at REAL NOT NULL,
          started_at REAL, finished_at REAL);
        CREATE TABLE runs (job_id TEXT NOT NULL, idx INTEGER NOT NULL, status TEXT NOT NULL,
          planner TEXT NOT NULL, params TEXT NOT NULL, seed INTEGER NOT NULL,
          scenario TEXT NOT NULL, attempts INTEGER NOT NULL DEFAULT 0, error TEXT, note TEXT,
          metrics TEXT, trajectory TEXT, worker TEXT, started_at REAL, finished_at REAL,
          PRIMARY KEY (job_id, idx));
        PRAGMA user_version=1;""")
        db.execute("INSERT INTO jobs VALUES ('j', NULL, 'queued', 1, NULL, '{}', NULL, NULL, "
                   "?, NULL, NULL)", (time.time(),))
        db.execute("INSERT INTO runs (job_id, idx, status, planner, params, seed, scenario) "
                   "VALUES ('j', 0, 'queued', 'mpc-fmcbf', '{}', 7, ?)",
                   ('{"name": "old", "simulation": {"seed": 7}}',))
        traj = {"t": [0.0, 0.01, 0.02], "x": [1.0, 1.5, 2.0], "y": [0.0, 0.0, 0.25]}
        db.execute("INSERT INTO runs (job_id, idx, status, planner, params, seed, scenario, "
                   "metrics, trajectory) VALUES ('j', 1, 'succeeded', 'mpc-fmcbf', '{}', 8, ?, "
                   "'{\"reached\": true}', ?)",
                   ('{"name": "old", "simulation": {"seed": 8}}', json.dumps(traj)))
    store = Store(path)
    (_, _, payload), = store.claim_runs(1)
    assert payload["scenario"]["name"] == "old" and payload["scenario"]["simulation"]["seed"] == 7
    run = store.run("j", 1)  # the JSON trajectory, moved to float64 columns
    assert run["trajectory"] == traj and run["metrics"] == {"reached": True}
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT trajectory IS NULL, samples FROM runs WHERE idx=1"
                          ).fetchone() == (1, 3)
