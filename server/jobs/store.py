"""The SQLite job store: jobs, their runs and each run's result, written run by run.

One file, `<AUV_DATA_DIR>/jobs.sqlite3`, in WAL mode: every finished run is committed on
its own, so killing the server (even with SIGKILL) loses at most the runs that were in
flight. `recover()` at startup puts those back in the queue (or fails them after
`max_run_attempts` tries), so no job stays "running" without a worker behind it.

One writer: every write goes through a single thread with its own connection, in short
transactions, so the API's request threads and the job runner never contend for the
write lock; a lock held from outside (another process on the file) is waited for
(`busy_timeout`) and retried, never dropped. Reads open their own short connections
(WAL readers never wait for the writer).

A job's scenario is stored once (`scenarios`), not once per run: a run names its
scenario and its seed, and the seed is set in the scenario when the run is claimed.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from server.jobs.sqlite import StoreDamaged, Writer, check_file, is_damage

__all__ = ["JobConflict", "JobNotFound", "RunSpec", "Store", "StoreDamaged", "check_file"]

SCHEMA_VERSION = 2
TERMINAL = ("succeeded", "failed", "cancelled")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    label TEXT,
    status TEXT NOT NULL,              -- queued | running | succeeded | failed | cancelled
    total INTEGER NOT NULL,
    error TEXT,
    request TEXT NOT NULL,             -- the submitted body's summary (JSON)
    idempotency_key TEXT UNIQUE,
    body_hash TEXT,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL
);
CREATE INDEX IF NOT EXISTS jobs_created ON jobs(created_at);
CREATE TABLE IF NOT EXISTS runs (
    job_id TEXT NOT NULL REFERENCES jobs(id),
    idx INTEGER NOT NULL,
    status TEXT NOT NULL,              -- queued | running | succeeded | failed | cancelled
    planner TEXT NOT NULL,
    params TEXT NOT NULL,              -- overrides on top of the scenario's (JSON)
    seed INTEGER NOT NULL,             -- set as simulation.seed of its scenario
    scenario_id INTEGER NOT NULL REFERENCES scenarios(id),
    attempts INTEGER NOT NULL DEFAULT 0,
    error TEXT,
    note TEXT,
    metrics TEXT,
    trajectory TEXT,
    worker TEXT,
    started_at REAL,
    finished_at REAL,
    PRIMARY KEY (job_id, idx)
);
CREATE INDEX IF NOT EXISTS runs_status ON runs(status);
CREATE TABLE IF NOT EXISTS scenarios (
    id INTEGER PRIMARY KEY,
    job_id TEXT NOT NULL REFERENCES jobs(id),
    body TEXT NOT NULL                 -- the scenario (JSON), shared by the job's runs
);
CREATE INDEX IF NOT EXISTS scenarios_job ON scenarios(job_id);
"""

# Version 1 kept the whole scenario in every run; moved to `scenarios`, one row per run.
_MIGRATE_1 = """
CREATE TABLE IF NOT EXISTS scenarios (id INTEGER PRIMARY KEY, job_id TEXT NOT NULL
    REFERENCES jobs(id), body TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS scenarios_job ON scenarios(job_id);
ALTER TABLE runs ADD COLUMN scenario_id INTEGER REFERENCES scenarios(id);
INSERT INTO scenarios (id, job_id, body) SELECT rowid, job_id, scenario FROM runs;
UPDATE runs SET scenario_id = rowid;
ALTER TABLE runs DROP COLUMN scenario;
"""




class JobNotFound(LookupError):
    pass


class JobConflict(RuntimeError):
    pass


@dataclass
class RunSpec:
    """One run to do: the scenario (with seed), the planner and parameter overrides."""

    scenario: dict[str, Any]  # shared by runs of one job: stored once per distinct object
    planner: str
    params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0  # the run's simulation.seed (overrides the scenario's)


def _dumps(v: Any) -> str:
    return json.dumps(v, separators=(",", ":"), allow_nan=False)


def _loads(v: str | None) -> Any:
    return None if v is None else json.loads(v)


def _seeded(scenario: dict[str, Any], seed: int) -> dict[str, Any]:
    scenario.setdefault("simulation", {})["seed"] = seed
    return scenario


class Store:
    def __init__(self, path: Path, busy_timeout_s: float = 5.0):
        self.path = Path(path)
        self.busy_timeout_s = busy_timeout_s
        self.path.parent.mkdir(parents=True, exist_ok=True)
        check_file(self.path)
        self.state = "ok"  # or "damaged: <reason>" once a read or write finds it so
        try:
            with self.connect() as db:
                db.execute("PRAGMA journal_mode=WAL")
                version = db.execute("PRAGMA user_version").fetchone()[0]
                has_runs = db.execute("SELECT 1 FROM sqlite_master WHERE name='runs'"
                                      ).fetchone()
                if has_runs and version == 1:
                    db.executescript("BEGIN IMMEDIATE;" + _MIGRATE_1 + "COMMIT;")
                db.executescript(_SCHEMA)
                db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        except sqlite3.DatabaseError as exc:
            if is_damage(exc):
                raise StoreDamaged(self.path, str(exc)) from None
            raise
        self._writer = Writer(self._open)

    def _open(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, timeout=self.busy_timeout_s, isolation_level=None,
                             check_same_thread=False)
        db.row_factory = sqlite3.Row
        # WAL + NORMAL: a committed run survives a killed process (not a power cut).
        db.execute("PRAGMA synchronous=NORMAL")
        db.execute(f"PRAGMA busy_timeout={int(self.busy_timeout_s * 1000)}")
        return db

    def close(self) -> None:
        self._writer.close()

    def note_error(self, exc: sqlite3.DatabaseError) -> None:
        """Remember a damaged file, so /api/health reports it."""
        if is_damage(exc):
            self.state = f"damaged: {exc}"

    @contextmanager
    def connect(self) -> Iterator[sqlite3.Connection]:
        """A short reading connection (writes go through `write`)."""
        db = self._open()
        try:
            yield db
        except sqlite3.DatabaseError as exc:
            self.note_error(exc)
            raise
        finally:
            db.close()

    def write(self, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        """Run `fn(db)` as one transaction on the writer thread; its result or error."""
        try:
            return self._writer.call(fn)
        except sqlite3.DatabaseError as exc:
            self.note_error(exc)
            raise

    # -- jobs ---------------------------------------------------------------------------

    def create_job(self, runs: Sequence[RunSpec], request: dict[str, Any],
                   label: str | None = None, idempotency_key: str | None = None,
                   body_hash: str | None = None) -> tuple[str, bool]:
        """Insert a job and its runs; returns (job id, created). With an idempotency key
        already used for the same body, returns that job; for another body, JobConflict.
        Each distinct scenario is encoded and stored once, however many runs share it."""
        now = time.time()
        texts: dict[int, str] = {}
        for r in runs:  # encoded before the transaction: the write lock is held briefly
            if id(r.scenario) not in texts:
                texts[id(r.scenario)] = _dumps(r.scenario)
        by_digest: dict[str, str] = {}
        for key, text in texts.items():  # equal scenarios from different objects: one row
            texts[key] = by_digest.setdefault(hashlib.sha256(text.encode()).hexdigest(), text)
        bodies = list(dict.fromkeys(by_digest.values()))
        slot = {text: k for k, text in enumerate(bodies)}

        def insert(db: sqlite3.Connection) -> tuple[str, bool]:
            if idempotency_key is not None:
                row = db.execute("SELECT id, body_hash FROM jobs WHERE idempotency_key=?",
                                 (idempotency_key,)).fetchone()
                if row is not None:
                    if row["body_hash"] != body_hash:
                        raise JobConflict(row["id"])
                    return row["id"], False
            job_id = uuid.uuid4().hex
            db.execute(
                "INSERT INTO jobs (id, label, status, total, request, idempotency_key, "
                "body_hash, created_at) VALUES (?, ?, 'queued', ?, ?, ?, ?, ?)",
                (job_id, label, len(runs), _dumps(request), idempotency_key, body_hash, now))
            ids = []
            for body in bodies:
                cur = db.execute("INSERT INTO scenarios (job_id, body) VALUES (?, ?)",
                                 (job_id, body))
                ids.append(cur.lastrowid)
            db.executemany(
                "INSERT INTO runs (job_id, idx, status, planner, params, seed, scenario_id) "
                "VALUES (?, ?, 'queued', ?, ?, ?, ?)",
                [(job_id, i, r.planner, _dumps(r.params), r.seed,
                  ids[slot[texts[id(r.scenario)]]]) for i, r in enumerate(runs)])
            return job_id, True

        return self.write(insert)

    def _counts(self, db: sqlite3.Connection, job_id: str) -> dict[str, int]:
        counts = dict.fromkeys(("queued", "running", "succeeded", "failed", "cancelled"), 0)
        for row in db.execute("SELECT status, count(*) AS n FROM runs WHERE job_id=? "
                              "GROUP BY status", (job_id,)):
            counts[row["status"]] = row["n"]
        return counts

    def _job_dict(self, db: sqlite3.Connection, row: sqlite3.Row) -> dict[str, Any]:
        d = dict(row)
        d["request"] = _loads(d["request"])
        d.pop("body_hash", None)
        d["counts"] = self._counts(db, row["id"])
        return d

    def get_job(self, job_id: str) -> dict[str, Any]:
        with self.connect() as db:
            row = db.execute("SELECT * FROM jobs WHERE id=?", (job_id,)).fetchone()
            if row is None:
                raise JobNotFound(job_id)
            return self._job_dict(db, row)

    def list_jobs(self, limit: int, offset: int,
                  status: str | None = None) -> tuple[list[dict[str, Any]], int]:
        where, args = ("WHERE status=?", [status]) if status else ("", [])
        with self.connect() as db:
            total = db.execute(f"SELECT count(*) FROM jobs {where}", args).fetchone()[0]
            rows = db.execute(
                f"SELECT * FROM jobs {where} ORDER BY created_at DESC, id LIMIT ? OFFSET ?",
                [*args, limit, offset]).fetchall()
            return [self._job_dict(db, r) for r in rows], total

    def cancel_job(self, job_id: str) -> dict[str, Any]:
        """Cancel a queued or running job: its queued runs become cancelled; runs already
        running finish and are kept. JobConflict if the job had already ended."""
        now = time.time()

        def cancel(db: sqlite3.Connection) -> None:
            row = db.execute("SELECT status FROM jobs WHERE id=?", (job_id,)).fetchone()
            if row is None:
                raise JobNotFound(job_id)
            if row["status"] in TERMINAL:
                raise JobConflict(row["status"])
            db.execute("UPDATE runs SET status='cancelled', finished_at=? "
                       "WHERE job_id=? AND status='queued'", (now, job_id))
            db.execute("UPDATE jobs SET status='cancelled', finished_at=?, "
                       "error='cancelled by request' WHERE id=?", (now, job_id))

        self.write(cancel)
        return self.get_job(job_id)

    # -- runs ---------------------------------------------------------------------------

    def runs(self, job_id: str, trajectory: bool = False) -> list[dict[str, Any]]:
        cols = "*" if trajectory else ("job_id, idx, status, planner, params, seed, attempts, "
                                       "error, note, metrics, worker, started_at, finished_at")
        with self.connect() as db:
            rows = db.execute(f"SELECT {cols} FROM runs WHERE job_id=? ORDER BY idx",
                              (job_id,)).fetchall()
        return [self._run_dict(r) for r in rows]

    def run(self, job_id: str, idx: int) -> dict[str, Any] | None:
        """One run with its trajectory and its scenario (its seed set)."""
        with self.connect() as db:
            row = db.execute("SELECT r.*, s.body AS scenario FROM runs r JOIN scenarios s "
                             "ON s.id = r.scenario_id WHERE r.job_id=? AND r.idx=?",
                             (job_id, idx)).fetchone()
        if row is None:
            return None
        d = self._run_dict(row)
        d["scenario"] = _seeded(d["scenario"], d["seed"])
        return d

    @staticmethod
    def _run_dict(row: sqlite3.Row) -> dict[str, Any]:
        d = dict(row)
        for k in ("params", "metrics", "trajectory", "scenario"):
            if k in d:
                d[k] = _loads(d[k])
        return d

    def claim_runs(self, n: int) -> list[tuple[str, int, dict[str, Any]]]:
        """Mark up to n queued runs (oldest job first) running; returns their payloads."""
        if n <= 0:
            return []
        now = time.time()

        def claim(db: sqlite3.Connection) -> list[sqlite3.Row]:
            rows = db.execute(
                "SELECT r.job_id, r.idx, r.planner, r.params, r.seed, r.scenario_id FROM runs r "
                "JOIN jobs j ON j.id = r.job_id WHERE r.status='queued' "
                "AND j.status IN ('queued', 'running') ORDER BY j.created_at, r.idx LIMIT ?",
                (n,)).fetchall()
            for r in rows:
                db.execute("UPDATE runs SET status='running', attempts=attempts+1, "
                           "started_at=? WHERE job_id=? AND idx=?", (now, r["job_id"], r["idx"]))
                db.execute("UPDATE jobs SET status='running', started_at=coalesce(started_at, ?)"
                           " WHERE id=? AND status='queued'", (now, r["job_id"]))
            return rows

        rows = self.write(claim)
        bodies: dict[int, str] = {}
        if rows:
            with self.connect() as db:
                for sid in {r["scenario_id"] for r in rows}:
                    bodies[sid] = db.execute("SELECT body FROM scenarios WHERE id=?",
                                             (sid,)).fetchone()[0]
        return [(r["job_id"], r["idx"], {"scenario": _seeded(_loads(bodies[r["scenario_id"]]),
                                                             r["seed"]),
                                         "planner": r["planner"],
                                         "params": _loads(r["params"])}) for r in rows]

    def finish_run(self, job_id: str, idx: int, result: dict[str, Any]) -> None:
        """Record a run's result ({"metrics", "trajectory"} or {"error"}) in one commit,
        and close the job when it was its last run."""
        now = time.time()
        metrics = trajectory = None
        if "error" not in result:
            metrics, trajectory = _dumps(result["metrics"]), _dumps(result["trajectory"])

        def finish(db: sqlite3.Connection) -> None:
            if metrics is None:
                db.execute("UPDATE runs SET status='failed', error=?, finished_at=?, worker=? "
                           "WHERE job_id=? AND idx=? AND status='running'",
                           (result["error"], now, result.get("worker"), job_id, idx))
            else:
                db.execute("UPDATE runs SET status='succeeded', error=NULL, metrics=?, "
                           "trajectory=?, finished_at=?, worker=? "
                           "WHERE job_id=? AND idx=? AND status='running'",
                           (metrics, trajectory, now, result.get("worker"), job_id, idx))
            self._close_if_done(db, job_id, now)

        self.write(finish)

    def requeue_run(self, job_id: str, idx: int, note: str, count_attempt: bool,
                    max_attempts: int) -> None:
        """Put a running run back in the queue (its worker was lost), or fail it when it
        has used its attempts."""
        now = time.time()

        def requeue(db: sqlite3.Connection) -> None:
            self._requeue(db, job_id, idx, note, count_attempt, max_attempts, now)
            self._close_if_done(db, job_id, now)

        self.write(requeue)

    def _requeue(self, db, job_id, idx, note, count_attempt, max_attempts, now) -> None:
        row = db.execute("SELECT r.attempts, j.status AS job_status FROM runs r JOIN jobs j "
                         "ON j.id=r.job_id WHERE r.job_id=? AND r.idx=? AND r.status='running'",
                         (job_id, idx)).fetchone()
        if row is None:
            return
        if row["job_status"] == "cancelled":  # nothing would ever claim it again
            db.execute("UPDATE runs SET status='cancelled', finished_at=?, note=? "
                       "WHERE job_id=? AND idx=?", (now, note, job_id, idx))
            return
        attempts = row["attempts"] if count_attempt else row["attempts"] - 1
        if attempts >= max_attempts:
            db.execute("UPDATE runs SET status='failed', attempts=?, finished_at=?, error=? "
                       "WHERE job_id=? AND idx=?",
                       (attempts, now, f"{note}; gave up after {attempts} attempts",
                        job_id, idx))
        else:
            db.execute("UPDATE runs SET status='queued', attempts=?, started_at=NULL, note=? "
                       "WHERE job_id=? AND idx=?", (attempts, note, job_id, idx))

    def _close_if_done(self, db: sqlite3.Connection, job_id: str, now: float) -> None:
        job = db.execute("SELECT status FROM jobs WHERE id=?", (job_id,)).fetchone()
        if job is None or job["status"] in TERMINAL:
            return
        c = self._counts(db, job_id)
        if c["queued"] or c["running"]:
            return
        if c["failed"]:
            first = db.execute("SELECT idx, error FROM runs WHERE job_id=? AND status='failed' "
                               "ORDER BY idx LIMIT 1", (job_id,)).fetchone()
            total = sum(c.values())
            error = (f"{c['failed']} of {total} runs failed; first: runs[{first['idx']}]: "
                     f"{first['error']}")
            db.execute("UPDATE jobs SET status='failed', error=?, finished_at=? WHERE id=?",
                       (error, now, job_id))
        else:
            db.execute("UPDATE jobs SET status='succeeded', finished_at=? WHERE id=?",
                       (now, job_id))

    def recover(self, max_attempts: int) -> dict[str, int]:
        """At startup: runs left 'running' by a dead server go back to the queue (or fail
        after max_attempts); jobs with nothing left to do are closed."""
        now = time.time()
        note = "interrupted: the server stopped while this run was running"

        def recover(db: sqlite3.Connection) -> dict[str, int]:
            stale = db.execute("SELECT job_id, idx FROM runs WHERE status='running'"
                               ).fetchall()
            for r in stale:
                self._requeue(db, r["job_id"], r["idx"], note, True, max_attempts, now)
            open_jobs = db.execute("SELECT id FROM jobs WHERE status IN ('queued', 'running')"
                                   ).fetchall()
            for j in open_jobs:
                self._close_if_done(db, j["id"], now)
            return {"interrupted_runs": len(stale), "open_jobs": len(open_jobs)}

        return self.write(recover)
