"""The job store's tables and the migrations from earlier versions.

Version 1 kept the whole scenario in every run; version 2 keeps it once a job
(`scenarios`). Version 3 stores a run's trajectory as float64 columns in 64 KiB chunks
(`traj_chunks`; `traj_keys`, `samples`, `traj_bytes`, `traj_stride` in the run), adds
CRC-32s of the metrics, the chunks and the scenarios, and the `meta` table of the
store's id and counters (see server/jobs/ledger.py).
"""

from __future__ import annotations

import json
import logging
import sqlite3
import uuid

from server.jobs.ledger import Counts
from server.jobs.records import Encoded, chunks, encode

log = logging.getLogger("server")

SCHEMA_VERSION = 3

SCHEMA = """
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
    trajectory TEXT,                   -- before version 3: the trajectory as JSON
    worker TEXT,
    started_at REAL,
    finished_at REAL,
    crc INTEGER,                       -- CRC-32 of metrics
    traj_keys TEXT,                    -- the trajectory's columns (JSON list)
    samples INTEGER,                   -- samples stored per column
    traj_stride INTEGER,               -- 1, or every stride-th sample was kept
    recorded INTEGER,                  -- samples the run recorded
    traj_bytes INTEGER,                -- its block's size: 8 x samples x columns
    PRIMARY KEY (job_id, idx)
);
CREATE INDEX IF NOT EXISTS runs_status ON runs(status);
CREATE TABLE IF NOT EXISTS scenarios (
    id INTEGER PRIMARY KEY,
    job_id TEXT NOT NULL REFERENCES jobs(id),
    body TEXT NOT NULL,                -- the scenario (JSON), shared by the job's runs
    crc INTEGER                        -- CRC-32 of body
);
CREATE INDEX IF NOT EXISTS scenarios_job ON scenarios(job_id);
CREATE TABLE IF NOT EXISTS traj_chunks (
    job_id TEXT NOT NULL,
    idx INTEGER NOT NULL,
    k INTEGER NOT NULL,                -- bytes k*65536 .. of the run's block
    data BLOB NOT NULL,                -- float64 columns, one after the other
    crc INTEGER NOT NULL,              -- CRC-32 of data
    PRIMARY KEY (job_id, idx, k)
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value);
"""

_MIGRATE_1 = """
CREATE TABLE IF NOT EXISTS scenarios (id INTEGER PRIMARY KEY, job_id TEXT NOT NULL
    REFERENCES jobs(id), body TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS scenarios_job ON scenarios(job_id);
ALTER TABLE runs ADD COLUMN scenario_id INTEGER REFERENCES scenarios(id);
INSERT INTO scenarios (id, job_id, body) SELECT rowid, job_id, scenario FROM runs;
UPDATE runs SET scenario_id = rowid;
ALTER TABLE runs DROP COLUMN scenario;
"""

_V3_RUN_COLUMNS = ("crc INTEGER", "traj_keys TEXT", "samples INTEGER", "traj_stride INTEGER",
                   "recorded INTEGER", "traj_bytes INTEGER")


def has_tables(db: sqlite3.Connection) -> bool:
    return db.execute("SELECT 1 FROM sqlite_master WHERE name='jobs'").fetchone() is not None


def migrate(db: sqlite3.Connection, max_run_bytes: int) -> None:
    """Bring a store of any earlier version to SCHEMA_VERSION (each step one transaction;
    trajectories are re-encoded a batch of runs a transaction)."""
    version = db.execute("PRAGMA user_version").fetchone()[0]
    has_runs = db.execute("SELECT 1 FROM sqlite_master WHERE name='runs'").fetchone()
    if has_runs and version == 1:
        db.executescript("BEGIN IMMEDIATE;" + _MIGRATE_1 + "COMMIT;")
        version = 2
    if has_runs and version == 2:
        cols = {r[1] for r in db.execute("PRAGMA table_info(runs)")}
        db.execute("BEGIN IMMEDIATE")
        for col in _V3_RUN_COLUMNS:
            if col.split()[0] not in cols:
                db.execute(f"ALTER TABLE runs ADD COLUMN {col}")
        if "crc" not in {r[1] for r in db.execute("PRAGMA table_info(scenarios)")}:
            db.execute("ALTER TABLE scenarios ADD COLUMN crc INTEGER")
        db.execute("COMMIT")
        _reencode_trajectories(db, max_run_bytes)
    db.executescript(SCHEMA)
    db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")


def _reencode_trajectories(db: sqlite3.Connection, max_run_bytes: int, batch: int = 50) -> None:
    db.executescript(SCHEMA)  # traj_chunks
    last, n = -1, 0
    while True:
        rows = db.execute("SELECT rowid, job_id, idx, trajectory FROM runs WHERE trajectory "
                          "IS NOT NULL AND rowid > ? ORDER BY rowid LIMIT ?",
                          (last, batch)).fetchall()
        if not rows:
            break
        last = rows[-1][0]
        db.execute("BEGIN IMMEDIATE")
        for rowid, job_id, idx, text in rows:
            try:
                enc = encode(json.loads(text), max_run_bytes)
            except (ValueError, TypeError, AttributeError):
                continue  # left as it was: reading it says it is damaged
            if enc.keys is None:
                continue  # not columns of numbers: kept as JSON
            store_trajectory(db, job_id, idx, enc)
            db.execute("UPDATE runs SET trajectory=NULL WHERE rowid=?", (rowid,))
            n += 1
        db.execute("COMMIT")
    if n:
        log.warning("job store: %d stored trajectories moved to the version 3 format", n)


def store_trajectory(db: sqlite3.Connection, job_id: str, idx: int, enc: Encoded) -> None:
    """The run's trajectory fields and chunks (replacing any it had)."""
    db.execute("DELETE FROM traj_chunks WHERE job_id=? AND idx=?", (job_id, idx))
    db.executemany("INSERT INTO traj_chunks (job_id, idx, k, data, crc) VALUES (?, ?, ?, ?, ?)",
                   [(job_id, idx, k, data, c) for k, data, c in chunks(enc.block)])
    db.execute("UPDATE runs SET trajectory=?, traj_keys=?, samples=?, traj_stride=?, "
               "recorded=?, traj_bytes=? WHERE job_id=? AND idx=?",
               (enc.json_text, enc.keys, enc.samples, enc.stride, enc.recorded,
                len(enc.block or b""), job_id, idx))


def counts(db: sqlite3.Connection) -> Counts:
    """The store's id and counters from `meta` (made from the data for an older store)."""
    meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
    if "store_id" not in meta:
        jobs = db.execute("SELECT count(*) FROM jobs").fetchone()[0]
        finished = db.execute("SELECT count(*) FROM runs WHERE status IN "
                              "('succeeded', 'failed')").fetchone()[0]
        meta = {"store_id": uuid.uuid4().hex, "writes": 0, "jobs": jobs, "finished": finished}
        db.execute("BEGIN IMMEDIATE")
        db.executemany("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", meta.items())
        db.execute("COMMIT")
    return Counts(str(meta["store_id"]), int(meta["writes"]), int(meta["jobs"]),
                  int(meta["finished"]))


def bump(db: sqlite3.Connection, key: str, n: int = 1) -> None:
    db.execute("UPDATE meta SET value = value + ? WHERE key = ?", (n, key))
