"""The library's process pool (planner/sim/run.py `WorkerPool`): it knows its workers
through the context that starts them, kills them all on `abort()` and keeps serving, and
leaves none behind on `close()`."""

from __future__ import annotations

import os
import time

import psutil

from planner.sim.run import WorkerPool


def _pid(_: object) -> int:
    return os.getpid()


def _gone(pid: int, bound_s: float = 30.0) -> bool:
    """Whether the process ends (or is left a zombie) within the bound."""
    end = time.monotonic() + bound_s
    while time.monotonic() < end:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.05)
    return False


def test_the_pool_lists_kills_and_replaces_its_workers():
    pool = WorkerPool(1, initializer=None)
    try:
        first = pool.submit(_pid, None).result(timeout=120)
        assert pool.pids() == [first]
        pool.abort()
        assert _gone(first), "abort() left its worker running"
        second = pool.submit(_pid, None).result(timeout=120)  # a fresh pool serves on
        assert second != first and pool.pids() == [second]
    finally:
        pool.close()
    assert _gone(second), "close() left its worker running"
