"""The job store's ledger: a small file beside the store that witnesses what it held.

`jobs.sqlite3.ledger` holds the store's id and three counters (write transactions, jobs
created, runs finished), rewritten after every commit (one `pwrite` of a fixed-width
line: a killed process leaves the old line or the new one). The store keeps the same
counters in its `meta` table, in the same transactions as the data. So at start:

- a store that held jobs and is now missing, 0 bytes or without its tables is refused
  (`StoreVanished`, one line) unless the operator asks for a fresh store;
- a store whose counters are behind the ledger's has lost commits (a damaged or deleted
  write-ahead log, or an older copy put back): `rollback_note` says what, in one line.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from server.jobs.sqlite import StoreDamaged

_LINE = re.compile(r"^auv-store-ledger 1 ([0-9a-f]{32}) (\d{20}) (\d{20}) (\d{20})\n$")


@dataclass(frozen=True)
class Counts:
    store_id: str
    writes: int
    jobs: int
    finished: int

    def line(self) -> bytes:
        return (f"auv-store-ledger 1 {self.store_id} {self.writes:020d} {self.jobs:020d} "
                f"{self.finished:020d}\n").encode()


class StoreVanished(StoreDamaged):
    """The store held jobs when last used and is now missing, empty or without tables."""

    def __init__(self, path: Path, seen: Counts, how: str):
        self.path, self.reason = path, how
        RuntimeError.__init__(
            self, f"the job store {path} held {seen.jobs} jobs when it was last used and "
            f"is now {how}; restore it from a backup, or start an empty store with "
            "--fresh-store (AUV_FRESH_STORE=1)")


def ledger_path(store: Path) -> Path:
    return store.with_name(store.name + ".ledger")


def read(store: Path) -> Counts | None:
    """The ledger's counts, or None when there is none (or it is not one)."""
    try:
        text = ledger_path(store).read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    m = _LINE.match(text)
    if m is None:
        return None
    return Counts(m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(4)))


def file_state(store: Path) -> str | None:
    """'missing', 'empty (0 bytes)', or None for a file with something in it."""
    try:
        size = store.stat().st_size
    except FileNotFoundError:
        return "missing"
    return "empty (0 bytes)" if size == 0 else None


def check_vanished(store: Path, how: str | None, fresh: bool) -> None:
    """StoreVanished if the store held jobs (says its ledger) and is now `how` (missing,
    empty, without tables), unless `fresh`."""
    seen = read(store)
    if how is not None and seen is not None and seen.jobs > 0 and not fresh:
        raise StoreVanished(store, seen, how)


def rollback_note(seen: Counts | None, now: Counts) -> str | None:
    """One line when the store is behind its ledger (commits it no longer has)."""
    if seen is None or seen.store_id != now.store_id or seen.writes <= now.writes:
        return None
    lost = seen.writes - now.writes
    parts = [f"{n} {what}" for n, what in ((seen.finished - now.finished, "finished runs"),
                                           (seen.jobs - now.jobs, "new jobs")) if n > 0]
    among = f" ({' and '.join(parts)})" if parts else ""
    return (f"the job store rolled back its last {lost} committed writes{among}: its "
            "write-ahead log was damaged or removed, or an older copy was put back; "
            "runs it lost are queued again")


class LedgerFile:
    """The ledger kept open by the store's writer thread."""

    def __init__(self, store: Path):
        self.path = ledger_path(store)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)

    def write(self, counts: Counts) -> None:
        line = counts.line()
        os.pwrite(self._fd, line, 0)
        if os.fstat(self._fd).st_size != len(line):
            os.ftruncate(self._fd, len(line))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
