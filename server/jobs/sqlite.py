"""SQLite plumbing of the job store: the one writer thread with a bounded wait for the
write lock, the integrity check at start, and telling a damaged file (or record) from a
busy one."""

from __future__ import annotations

import concurrent.futures as cf
import logging
import queue
import sqlite3
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger("server")
GRACE_S = 1.0  # beyond its wait, what a caller allows a write already under way to finish


class StoreDamaged(RuntimeError):
    """The SQLite file is not a database, or fails its integrity check (one line)."""

    def __init__(self, path: Path, reason: str):
        self.path, self.reason = path, reason
        super().__init__(
            f"the job store {path} is damaged ({reason}); stop the server, move the file "
            f"aside (mv {path} {path}.damaged) and start again with --fresh-store for an "
            "empty store, or restore a backup of it")


class StoreBusy(sqlite3.OperationalError):
    """The write lock is held from outside (another program on the file) for longer than
    the store waits: answered as 503 with Retry-After, nothing was written."""


class RecordDamaged(sqlite3.DatabaseError):
    """One record of an otherwise readable store is damaged: it does not decode, or does
    not match the checksum it was written with."""

    def __init__(self, what: str, reason: str):
        self.what, self.reason = what, reason
        super().__init__(f"the record of {what} is damaged ({reason})")


def is_damage(exc: sqlite3.DatabaseError) -> bool:
    """A DatabaseError that means a bad file or record, not a busy one."""
    if isinstance(exc, RecordDamaged):
        return True
    if isinstance(exc, StoreBusy):
        return False
    text = str(exc).lower()
    return not ("locked" in text or "busy" in text) and (
        "malformed" in text or "not a database" in text or "corrupt" in text
        or "disk image" in text or "could not decode" in text
        or not isinstance(exc, sqlite3.OperationalError))


def one_line(rows: list[str], limit: int = 160) -> str:
    """What an integrity check said, in one line: the first problem and how many more
    (`PRAGMA quick_check` answers one multi-line row, or one row a problem)."""
    problems = [line.strip() for row in rows for line in str(row).splitlines()
                if line.strip() and not line.strip().startswith("***")]
    if not problems:
        return "failed its integrity check"
    first = problems[0] if len(problems[0]) <= limit else problems[0][:limit] + "..."
    more = len(problems) - 1
    return first + (f" (and {more} more problem{'s' if more > 1 else ''})" if more else "")


def check_file(path: Path) -> None:
    """`PRAGMA quick_check` on an existing store; StoreDamaged (one line) if it fails."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return  # nothing to check; the ledger says whether something should be there
    try:
        db = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True, timeout=5.0)
        try:
            rows = [r[0] for r in db.execute("PRAGMA quick_check").fetchall()]
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        if is_damage(exc):
            raise StoreDamaged(path, one_line([str(exc)])) from None
        return  # busy or unreadable for another reason: the open that follows will say
    if rows != ["ok"]:
        raise StoreDamaged(path, one_line(rows))


class Writer:
    """The one thread that writes: a queue of transactions on one connection.

    Each call has a wait: the longest it may wait for the write lock, queued behind other
    writes or behind a lock held from outside. A call whose wait runs out before it
    starts is dropped (StoreBusy: nothing written); one under way is bounded by the
    same wait (the connection's busy timeout is what is left of it).
    """

    def __init__(self, connect: Callable[[], sqlite3.Connection],
                 after_commit: Callable[[sqlite3.Connection], None] | None = None):
        self._connect = connect
        self._after_commit = after_commit
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="store-writer", daemon=True)
        self._thread.start()

    def call(self, fn: Callable[[sqlite3.Connection], Any], wait_s: float) -> Any:
        fut: cf.Future = cf.Future()
        self._queue.put((fn, fut, time.monotonic() + wait_s))
        try:
            return fut.result(timeout=wait_s + GRACE_S)
        except cf.TimeoutError:
            if fut.cancel():  # never started: nothing was written
                raise StoreBusy(f"database is locked: no write lock within {wait_s:g} s"
                                ) from None
            return fut.result()  # under way: its own busy timeout bounds it

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=30)

    def _loop(self) -> None:
        db = self._connect()
        try:
            while (item := self._queue.get()) is not None:
                fn, fut, deadline = item
                if not fut.set_running_or_notify_cancel():
                    continue  # its caller gave up
                try:
                    fut.set_result(self._run(db, fn, deadline))
                except BaseException as exc:  # noqa: BLE001 (handed to the caller)
                    fut.set_exception(exc)
        finally:
            db.close()

    def _run(self, db: sqlite3.Connection, fn: Callable[[sqlite3.Connection], Any],
             deadline: float) -> Any:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise StoreBusy("database is locked: the write lock is held from outside")
            db.execute(f"PRAGMA busy_timeout={max(1, int(left * 1000))}")
            try:
                db.execute("BEGIN IMMEDIATE")
            except sqlite3.OperationalError as exc:
                if is_damage(exc):
                    raise
                time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
                continue
            try:
                out = fn(db)
            except BaseException:
                db.execute("ROLLBACK")
                raise
            try:
                db.execute("COMMIT")
            except BaseException:
                if db.in_transaction:
                    db.execute("ROLLBACK")
                raise
            if self._after_commit is not None:
                try:
                    self._after_commit(db)
                except Exception:  # the ledger is a witness; the data is committed
                    log.exception("cannot update the store's ledger")
            return out
