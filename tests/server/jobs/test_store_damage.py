"""Store damage that used to go unnoticed (issue 20, point 10): a damaged record is found
when read and said to be damaged (not busy); a store that held jobs and is now empty is
refused unless a fresh one is asked for; commits lost with a damaged write-ahead log are
reported; every one of these in one line."""

from __future__ import annotations

import random
import shutil
import sqlite3
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.jobs.ledger import StoreVanished
from server.jobs.preflight import problems
from server.jobs.store import RunSpec, Store, StoreDamaged, check_file
from tests.helpers.rest import free_port, test_settings, tiny

MARK = 1234.5678  # the first time of run 1's trajectory: findable in the file


def _result(i: int) -> dict:
    n = 50
    return {"metrics": {"reached": True, "collided": False, "min_clearance": 1.2966,
                        "path_length": 21.4798 + i, "travel_time": 12.83, "steps": 129,
                        "step_time_ms": {"median": 0.86, "p95": 3.2, "max": 12.6},
                        "infeasible_steps": 0, "planner": "mpc-fmcbf", "marker": f"run-{i}"},
            "trajectory": {k: [(MARK if i == 1 and k == "t" else 0.5) + j for j in range(n)]
                           for k in ("t", "x", "y", "heading", "u", "r")}}


def _finished_store(path: Path, runs: int = 3) -> str:
    store = Store(path)
    job_id, _ = store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, i) for i in range(runs)],
                                 {"form": "runs"})
    for jid, idx, _ in store.claim_runs(runs):
        store.finish_run(jid, idx, _result(idx))
    store.close()
    with sqlite3.connect(path) as db:  # everything into the main file
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    return job_id


def _overwrite(path: Path, at: int, data: bytes) -> None:
    with open(path, "r+b") as f:
        f.seek(at)
        f.write(data)


def _damage(path: Path, how: str) -> None:
    raw = path.read_bytes()
    if how == "random bytes in the metrics":
        at = raw.index(b'"marker":"run-1"') - 40
        _overwrite(path, at, random.Random(0).randbytes(64))
    elif how == "a changed digit in the metrics":  # still valid UTF-8 and JSON
        at = raw.index(b'"path_length":22.4798')
        _overwrite(path, at, b'"path_length":92.4798')
    else:  # a changed value in the trajectory
        at = raw.index(struct.pack("<d", MARK))
        _overwrite(path, at, struct.pack("<d", MARK + 1))


@pytest.mark.parametrize("how", ["random bytes in the metrics",
                                 "a changed digit in the metrics",
                                 "a changed value in the trajectory"])
def test_a_damaged_record_is_503_damaged_not_busy_and_health_says_so(tmp_path, how):
    path = tmp_path / "jobs.sqlite3"
    job_id = _finished_store(path)
    _damage(path, how)
    check_file(path)  # the page structure is intact: quick_check passes
    with TestClient(create_app(test_settings(tmp_path))) as client:
        assert client.get(f"/api/jobs/{job_id}/runs/0").status_code == 200
        assert client.get("/api/health").json()["status"] == "ok"
        r = client.get(f"/api/jobs/{job_id}/runs/1")
        assert r.status_code == 503, r.text
        body = r.json()
        assert body["type"].endswith("/store-damaged") and "retry-after" not in r.headers
        assert f"run 1 of job {job_id}" in body["detail"] and "busy" not in body["detail"]
        health = client.get("/api/health").json()
        assert health["status"] == "degraded" and health["store"]["state"] == "damaged"
        assert f"run 1 of job {job_id}" in health["store"]["detail"]
        assert client.get(f"/api/jobs/{job_id}/runs/2").status_code == 200  # the rest reads


def test_a_store_that_held_jobs_and_is_now_empty_is_refused_unless_fresh(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    for _ in range(8):
        _finished_store(path, runs=1)
    path.write_bytes(b"")  # 0 bytes: SQLite would open it as a new, empty store
    with pytest.raises(StoreVanished) as exc:
        Store(path)
    assert "held 8 jobs" in str(exc.value) and "--fresh-store" in str(exc.value)
    (line,) = problems(test_settings(tmp_path), "127.0.0.1", free_port())
    assert "held 8 jobs" in line and "empty (0 bytes)" in line and "\n" not in line
    path.unlink()
    (line,) = problems(test_settings(tmp_path), "127.0.0.1", free_port())
    assert "is now missing" in line

    store = Store(path, fresh=True)  # told to start fresh
    assert store.list_jobs(10, 0)[1] == 0
    (note,) = store.notes
    assert "empty job store" in note and "8 jobs" in note
    store.close()
    assert problems(test_settings(tmp_path), "127.0.0.1", free_port()) == []  # it is the store now


def test_the_api_command_refuses_a_vanished_store_in_one_line(tmp_path):
    _finished_store(tmp_path / "jobs.sqlite3", runs=1)
    (tmp_path / "jobs.sqlite3").write_bytes(b"")
    out = subprocess.run([sys.executable, "-m", "planner", "api", "--port", str(free_port()),
                          "--data-dir", str(tmp_path)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2, out
    (line,) = out.stderr.strip().splitlines()
    assert "held 1 jobs" in line and "--fresh-store" in line


def test_commits_lost_with_a_damaged_wal_are_reported_in_one_line(tmp_path):
    """What a SIGKILL leaves (the store file and its write-ahead log, not checkpointed),
    with the log damaged after the runs were claimed: its last 4 commits are gone."""
    live, dead = tmp_path / "live", tmp_path / "dead"
    live.mkdir()
    dead.mkdir()
    store = Store(live / "jobs.sqlite3")
    job_id, _ = store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, i) for i in range(4)],
                                 {"form": "runs"})
    claimed = store.claim_runs(4)
    wal = live / "jobs.sqlite3-wal"
    intact = wal.stat().st_size
    for jid, idx, _ in claimed:
        store.finish_run(jid, idx, _result(idx))
    for name in ("jobs.sqlite3", "jobs.sqlite3-wal", "jobs.sqlite3.ledger"):
        shutil.copy(live / name, dead / name)  # the files as the killed server left them
    _overwrite(dead / "jobs.sqlite3-wal", intact + 24 + 100, b"\xff" * 64)

    again = Store(dead / "jobs.sqlite3")
    (note,) = again.notes
    assert "rolled back its last 4 committed writes (4 finished runs)" in note
    assert "\n" not in note
    assert [r["status"] for r in again.runs(job_id)] == ["running"] * 4  # to run again
    again.close()
    assert Store(dead / "jobs.sqlite3").notes == []  # said once: the ledger is set right
    store.close()


def test_health_shows_the_rollback_note(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    _finished_store(path, runs=2)
    ledger = tmp_path / "jobs.sqlite3.ledger"
    text = ledger.read_text().split()
    text[3] = f"{int(text[3]) + 2:020d}"  # the ledger saw 2 more writes than the file has
    text[5] = f"{int(text[5]) + 2:020d}"
    ledger.write_text(" ".join(text) + "\n")
    with TestClient(create_app(test_settings(tmp_path))) as client:
        (note,) = client.get("/api/health").json()["store"]["notes"]
        assert "rolled back its last 2 committed writes (2 finished runs)" in note
    with TestClient(create_app(test_settings(tmp_path))) as client:
        assert client.get("/api/health").json()["store"]["notes"] == []


def test_a_zeroed_page_is_refused_in_one_line(tmp_path):
    """The root page of the trajectories' table zeroed: quick_check answers a row of over
    50 lines (every page of the table's tree and overflow chains "never used"); the
    message is one line with the first problem and a count."""
    path = tmp_path / "jobs.sqlite3"
    store = Store(path)
    store.create_job([RunSpec(tiny(), "mpc-fmcbf", {}, i) for i in range(30)], {"form": "runs"})
    for jid, idx, _ in store.claim_runs(30):  # trajectories longer than a page: overflows
        store.finish_run(jid, idx, {"metrics": {"reached": True}, "trajectory": {
            k: [0.5 + j for j in range(400)] for k in ("t", "x", "y", "heading", "u", "r")}})
    store.close()
    with sqlite3.connect(path) as db:
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        root = db.execute("SELECT rootpage FROM sqlite_master WHERE name='traj_chunks'"
                          ).fetchone()[0]
    page = 4096
    _overwrite(path, (root - 1) * page, b"\0" * page)
    with sqlite3.connect(path) as db:
        rows = [r[0] for r in db.execute("PRAGMA quick_check")]
    assert sum(len(r.splitlines()) for r in rows) > 50  # what the message used to carry
    with pytest.raises(StoreDamaged) as exc:
        check_file(path)
    assert "\n" not in str(exc.value) and "more problems" in str(exc.value)
    (line,) = problems(test_settings(tmp_path), "127.0.0.1", free_port())
    assert str(path) in line and "\n" not in line
