"""The SQLite job store: jobs, their runs and each run's result, written run by run.

One file, `<AUV_DATA_DIR>/jobs.sqlite3`, in WAL mode: every finished run is committed on
its own, so killing the server (even with SIGKILL) loses at most the runs that were in
flight. `recover()` at startup puts those back in the queue (or fails them after
`max_run_attempts` tries), so no job stays "running" without a worker behind it.

One writer: every write goes through a single thread with its own connection, in short
transactions, so the API's request threads and the job runner never contend for the
write lock; a lock held from outside (another process on the file) is waited for at
most `busy_timeout_s` (AUV_STORE_WAIT_S), then the write is dropped with StoreBusy (503
with Retry-After). Reads open their own short connections (WAL readers never wait for
the writer).

A job's scenario is stored once (`scenarios`), not once per run: a run names its
scenario and its seed, and the seed is set in the scenario when the run is claimed.
Results are stored as server/jobs/records.py says (trajectories as float64 columns,
read a page at a time), each with a checksum: a damaged record is RecordDamaged when
read. The ledger beside the file (server/jobs/ledger.py) tells a store that vanished
or rolled back from a new one.
"""

from __future__ import annotations

import hashlib
import logging
import sqlite3
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from server.jobs import ledger, schema
from server.jobs.records import crc, dumps, encode, loads, page
from server.jobs.sqlite import (
    RecordDamaged,
    StoreBusy,
    StoreDamaged,
    Writer,
    check_file,
    is_damage,
)

__all__ = ["JobConflict", "JobNotFound", "RecordDamaged", "RunSpec", "Store", "StoreBusy",
           "StoreDamaged", "check_file", "check_store"]

SCHEMA_VERSION = schema.SCHEMA_VERSION
TERMINAL = ("succeeded", "failed", "cancelled")
STATUSES = ("queued", "running", *TERMINAL)
MAX_RUN_RESULT_BYTES = 32 * 2**20  # default of AUV_MAX_RUN_RESULT_BYTES
log = logging.getLogger("server")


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


def _seeded(scenario: dict[str, Any], seed: int) -> dict[str, Any]:
    scenario.setdefault("simulation", {})["seed"] = seed
    return scenario


def check_store(path: Path, fresh: bool = False) -> None:
    """The checks made before a store is opened: StoreDamaged (one line) for a file that
    fails its integrity check, StoreVanished for one that held jobs and is now missing or
    empty (unless `fresh`)."""
    check_file(path)
    ledger.check_vanished(path, ledger.file_state(path), fresh)


class Store:
    def __init__(self, path: Path, busy_timeout_s: float = 3.0, *, fresh: bool = False,
                 max_run_bytes: int = MAX_RUN_RESULT_BYTES):
        self.path = Path(path)
        self.busy_timeout_s = busy_timeout_s
        self.max_run_bytes = max_run_bytes
        self.path.parent.mkdir(parents=True, exist_ok=True)
        check_store(self.path, fresh)
        self.state = "ok"  # or "damaged: <reason>" once a read or write finds it so
        self.notes: list[str] = []  # said once at start: a rollback, a fresh store
        seen = ledger.read(self.path)
        try:
            with self.connect() as db:
                db.execute("PRAGMA journal_mode=WAL")
                if not schema.has_tables(db):
                    ledger.check_vanished(self.path, "without its tables", fresh)
                schema.migrate(db, max_run_bytes)
                now = schema.counts(db)
        except sqlite3.DatabaseError as exc:
            if is_damage(exc):
                raise StoreDamaged(self.path, str(exc).splitlines()[0]) from None
            raise
        note = ledger.rollback_note(seen, now)
        if note is None and fresh and seen is not None and seen.store_id != now.store_id:
            note = (f"started an empty job store (--fresh-store); the last one held "
                    f"{seen.jobs} jobs")
        if note:
            self.notes.append(note)
            log.warning("%s", note)
        self._ledger = ledger.LedgerFile(self.path)
        self._ledger.write(now)
        self._writer = Writer(self._open, after_commit=self._witness)

    def _witness(self, db: sqlite3.Connection) -> None:
        self._ledger.write(schema.counts(db))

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
        self._ledger.close()

    def note_error(self, exc: sqlite3.DatabaseError) -> None:
        """Remember a damaged file or record, so /api/health reports it."""
        if is_damage(exc):
            self.state = f"damaged: {exc}"

    @contextmanager
    def connect(self, what: str = "the job store") -> Iterator[sqlite3.Connection]:
        """A short reading connection (writes go through `write`); text that does not
        decode is RecordDamaged naming `what`."""
        db = self._open()
        try:
            yield db
        except sqlite3.OperationalError as exc:
            if "could not decode" in str(exc).lower():
                exc = RecordDamaged(what, "its text is not UTF-8")
            self.note_error(exc)
            raise exc from None
        except sqlite3.DatabaseError as exc:
            self.note_error(exc)
            raise
        finally:
            db.close()

    def write(self, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        """Run `fn(db)` as one transaction on the writer thread; its result or error.
        StoreBusy when the write lock is not had within `busy_timeout_s`."""
        def counted(db: sqlite3.Connection) -> Any:
            out = fn(db)
            schema.bump(db, "writes")
            return out

        try:
            return self._writer.call(counted, self.busy_timeout_s)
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
                texts[id(r.scenario)] = dumps(r.scenario)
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
                (job_id, label, len(runs), dumps(request), idempotency_key, body_hash, now))
            ids = []
            for body in bodies:
                cur = db.execute("INSERT INTO scenarios (job_id, body, crc) VALUES (?, ?, ?)",
                                 (job_id, body, crc(body)))
                ids.append(cur.lastrowid)
            db.executemany(
                "INSERT INTO runs (job_id, idx, status, planner, params, seed, scenario_id) "
                "VALUES (?, ?, 'queued', ?, ?, ?, ?)",
                [(job_id, i, r.planner, dumps(r.params), r.seed,
                  ids[slot[texts[id(r.scenario)]]]) for i, r in enumerate(runs)])
            schema.bump(db, "jobs")
            return job_id, True

        return self.write(insert)

    def _counts(self, db: sqlite3.Connection, job_id: str) -> dict[str, int]:
        counts = dict.fromkeys(STATUSES, 0)
        for row in db.execute("SELECT status, count(*) AS n FROM runs WHERE job_id=? "
                              "GROUP BY status", (job_id,)):
            if row["status"] not in counts:
                raise RecordDamaged(f"a run of job {job_id}",
                                    f"its status is {row['status']!r}"[:120])
            counts[row["status"]] = row["n"]
        return counts

    def _job_dict(self, db: sqlite3.Connection, row: sqlite3.Row) -> dict[str, Any]:
        d = dict(row)
        what = f"job {row['id']}"
        d["request"] = loads(d["request"], what)
        if d["status"] not in STATUSES:
            raise RecordDamaged(what, f"its status is {d['status']!r}"[:120])
        d.pop("body_hash", None)
        d["counts"] = self._counts(db, row["id"])
        return d

    def get_job(self, job_id: str) -> dict[str, Any]:
        with self.connect(f"job {job_id}") as db:
            row = db.execute("SELECT * FROM jobs WHERE id=?", (job_id,)).fetchone()
            if row is None:
                raise JobNotFound(job_id)
            return self._job_dict(db, row)

    def list_jobs(self, limit: int, offset: int,
                  status: str | None = None) -> tuple[list[dict[str, Any]], int]:
        where, args = ("WHERE status=?", [status]) if status else ("", [])
        with self.connect("a job in the list") as db:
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

    _RUN_COLS = ("job_id, idx, status, planner, params, seed, attempts, error, note, metrics, "
                 "crc, worker, started_at, finished_at")

    def runs(self, job_id: str) -> list[dict[str, Any]]:
        """A job's runs with their metrics (no trajectories), in order."""
        with self.connect(f"a run of job {job_id}") as db:
            rows = db.execute(f"SELECT {self._RUN_COLS} FROM runs WHERE job_id=? ORDER BY idx",
                              (job_id,)).fetchall()
        return [self._run_dict(r) for r in rows]

    def run(self, job_id: str, idx: int, offset: int = 0,
            limit: int | None = None) -> dict[str, Any] | None:
        """One run with its scenario (its seed set) and samples [offset, offset + limit)
        of its trajectory (`trajectory`, and `page` saying which: see records.page)."""
        what = f"run {idx} of job {job_id}"
        with self.connect(what) as db:
            row = db.execute(
                f"SELECT {', '.join('r.' + c.strip() for c in self._RUN_COLS.split(','))}, "
                "r.trajectory, r.traj_keys, r.samples, r.traj_bytes, r.traj_stride, r.recorded, "
                "s.body AS scenario, s.crc AS scenario_crc FROM runs r JOIN scenarios s ON "
                "s.id = r.scenario_id WHERE r.job_id=? AND r.idx=?", (job_id, idx)).fetchone()
            if row is None:
                return None
            d = self._run_dict(row)

            def fetch(first: int, last: int) -> list[tuple[int, bytes, int | None]]:
                return [tuple(r) for r in db.execute(
                    "SELECT k, data, crc FROM traj_chunks WHERE job_id=? AND idx=? AND k "
                    "BETWEEN ? AND ? ORDER BY k", (job_id, idx, first, last))]

            try:
                d["scenario"] = _seeded(loads(row["scenario"], f"the scenario of {what}",
                                              row["scenario_crc"]), d["seed"])
                d["trajectory"], d["page"] = page(dict(row), what, offset,
                                                  limit if limit is not None else 2**62, fetch)
            except RecordDamaged as exc:
                self.note_error(exc)
                raise
        for k in ("traj_keys", "samples", "traj_bytes", "traj_stride", "recorded",
                  "scenario_crc"):
            d.pop(k, None)
        return d

    def _run_dict(self, row: sqlite3.Row) -> dict[str, Any]:
        d = dict(row)
        what = f"run {d.get('idx')} of job {d.get('job_id')}"
        try:
            if d["status"] not in STATUSES:
                raise RecordDamaged(what, f"its status is {d['status']!r}"[:120])
            d["params"] = loads(d["params"], what)
            d["metrics"] = loads(d["metrics"], what, d.pop("crc", None))
            if not isinstance(d["params"], dict) or not isinstance(d["metrics"], dict | None):
                raise RecordDamaged(what, "its parameters or metrics are not objects")
        except RecordDamaged as exc:
            self.note_error(exc)
            raise
        d.pop("trajectory", None)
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
        bodies: dict[int, tuple[str, int | None]] = {}
        if rows:
            with self.connect("a claimed run's scenario") as db:
                for sid in {r["scenario_id"] for r in rows}:
                    body, check = db.execute("SELECT body, crc FROM scenarios WHERE id=?",
                                             (sid,)).fetchone()
                    bodies[sid] = (body, check)
        out = []
        for r in rows:
            what = f"the scenario of run {r['idx']} of job {r['job_id']}"
            try:
                body, check = bodies[r["scenario_id"]]
                payload = {"scenario": _seeded(loads(body, what, check), r["seed"]),
                           "planner": r["planner"], "params": loads(r["params"], what)}
            except RecordDamaged as exc:  # the run fails with the reason; the rest go on
                self.note_error(exc)
                payload = {"error": f"the job store is damaged: {exc}"}
            out.append((r["job_id"], r["idx"], payload))
        return out

    def finish_run(self, job_id: str, idx: int, result: dict[str, Any]) -> None:
        """Record a run's result ({"metrics", "trajectory"} or {"error"}) in one commit,
        and close the job when it was its last run. The trajectory is kept within
        `max_run_bytes` (thinned beyond: records.encode)."""
        now = time.time()
        metrics = enc = None
        if "error" not in result:
            metrics = dumps(result["metrics"])
            enc = encode(result["trajectory"], max(0, self.max_run_bytes - len(metrics)))

        def finish(db: sqlite3.Connection) -> None:
            if metrics is None:
                cur = db.execute(
                    "UPDATE runs SET status='failed', error=?, finished_at=?, worker=? "
                    "WHERE job_id=? AND idx=? AND status='running'",
                    (result["error"], now, result.get("worker"), job_id, idx))
            else:
                cur = db.execute(
                    "UPDATE runs SET status='succeeded', error=NULL, metrics=?, crc=?, "
                    "finished_at=?, worker=? WHERE job_id=? AND idx=? AND status='running'",
                    (metrics, crc(metrics), now, result.get("worker"), job_id, idx))
                if cur.rowcount:
                    schema.store_trajectory(db, job_id, idx, enc)
            if cur.rowcount:
                schema.bump(db, "finished")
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
