"""A lane of request work in its own worker processes: off the event loop, out of the
server's memory, with a cap on what is computed or waiting at once.

The fields (server/jobs/fieldwork.py) and the coast import (server/jobs/coastwork.py)
each have a lane. Its processes are spawned on first use (a server that never draws a
field pays nothing), `abort()` kills them (a call that timed out cannot be told to stop
otherwise), and a lane with `idle_s` retires its processes after that long without work,
so what they hold (the coast import's 1.1 GB land mask) comes back to the machine.
The processes are the library's pool (planner/sim/run.py `WorkerPool`, as the jobs'),
which knows its workers through the context it starts them with.
"""

from __future__ import annotations

import concurrent.futures as cf
import threading
from collections.abc import Callable
from typing import Any

from planner.sim.lifeline import watch_parent
from planner.sim.run import WorkerPool


class Busy(RuntimeError):
    """The lane's cap of calls computed or waiting is reached."""


class WorkLane:
    def __init__(self, fn: Callable[[Any], Any], workers: int, concurrency: int,
                 idle_s: float | None = None):
        self.fn = fn
        self.workers = workers
        self.concurrency = concurrency
        self.idle_s = idle_s
        self._lock = threading.RLock()  # cancelled futures call _release in our thread
        self._busy = 0
        self._pool: WorkerPool | None = None
        self._idle: threading.Timer | None = None

    def _executor(self) -> WorkerPool:
        if self._pool is None:
            self._pool = WorkerPool(self.workers, initializer=watch_parent)
        return self._pool

    def submit(self, payload: Any) -> cf.Future:
        """Start a call, or Busy when the cap is reached. The slot is held until the work
        ends (also when the client has given up), so the cap is honest."""
        with self._lock:
            if self._busy >= self.concurrency:
                raise Busy()
            if self._idle is not None:
                self._idle.cancel()
                self._idle = None
            self._busy += 1
            try:
                fut = self._executor().submit(self.fn, payload)  # a broken pool: replaced
            except BaseException:
                self._busy -= 1
                raise
        fut.add_done_callback(self._release)
        return fut

    def _release(self, _fut: cf.Future) -> None:
        with self._lock:
            self._busy -= 1
            if self._busy == 0 and self.idle_s is not None and self._pool is not None:
                self._idle = threading.Timer(self.idle_s, self._retire_if_idle)
                self._idle.daemon = True
                self._idle.start()

    def _retire_if_idle(self) -> None:
        with self._lock:
            if self._busy == 0:
                self._drop_pool()

    @property
    def busy(self) -> int:
        return self._busy

    def pids(self) -> list[int]:
        pool = self._pool
        return pool.pids() if pool is not None else []

    def abort(self) -> None:
        """Kill the lane's processes: the calls in flight fail (BrokenProcessPool)."""
        with self._lock:
            self._drop_pool()

    def _drop_pool(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.close()  # kills its workers, waits for them

    def close(self) -> None:
        with self._lock:
            if self._idle is not None:
                self._idle.cancel()
            self._drop_pool()
