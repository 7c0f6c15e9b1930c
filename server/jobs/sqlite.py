"""SQLite plumbing of the job store: the one writer thread, the integrity check at
start, and telling a damaged file from a busy one."""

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
RETRIES = 8  # attempts of a write whose lock is held from outside, each busy_timeout long


class StoreDamaged(RuntimeError):
    """The SQLite file is not a database, or fails its integrity check."""

    def __init__(self, path: Path, reason: str):
        self.path, self.reason = path, reason
        super().__init__(
            f"the job store {path} is damaged ({reason}); stop the server, move the file "
            f"aside (mv {path} {path}.damaged) and start again for an empty store, or "
            "restore a backup of it")


def is_damage(exc: sqlite3.DatabaseError) -> bool:
    """A DatabaseError that means a bad file, not a busy one."""
    text = str(exc).lower()
    return not ("locked" in text or "busy" in text) and (
        "malformed" in text or "not a database" in text or "corrupt" in text
        or "disk image" in text or not isinstance(exc, sqlite3.OperationalError))


def check_file(path: Path) -> None:
    """`PRAGMA quick_check` on an existing store; StoreDamaged if it fails."""
    path = Path(path)
    if not path.exists():
        return
    try:
        db = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True, timeout=5.0)
        try:
            rows = [r[0] for r in db.execute("PRAGMA quick_check").fetchall()]
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        if is_damage(exc):
            raise StoreDamaged(path, str(exc)) from None
        return  # busy or unreadable for another reason: the open that follows will say
    if rows != ["ok"]:
        raise StoreDamaged(path, "; ".join(str(r) for r in rows[:3]))


class Writer:
    """The one thread that writes: a queue of transactions on one connection."""

    def __init__(self, connect: Callable[[], sqlite3.Connection]):
        self._connect = connect
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="store-writer", daemon=True)
        self._thread.start()

    def call(self, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        fut: cf.Future = cf.Future()
        self._queue.put((fn, fut))
        return fut.result()

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=30)

    def _loop(self) -> None:
        db = self._connect()
        try:
            while (item := self._queue.get()) is not None:
                fn, fut = item
                try:
                    fut.set_result(self._run(db, fn))
                except BaseException as exc:  # noqa: BLE001 (handed to the caller)
                    fut.set_exception(exc)
        finally:
            db.close()

    @staticmethod
    def _run(db: sqlite3.Connection, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        for attempt in range(RETRIES):
            try:
                db.execute("BEGIN IMMEDIATE")
            except sqlite3.OperationalError as exc:
                if is_damage(exc) or attempt == RETRIES - 1:
                    raise
                log.warning("job store busy (%s); retrying the write", exc)
                time.sleep(min(2.0, 0.05 * 2 ** attempt))
                continue
            try:
                out = fn(db)
            except BaseException:
                db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")
            return out
        raise AssertionError("unreachable")
