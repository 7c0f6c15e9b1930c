"""Where runs execute: a bounded local pool of worker processes, or a Dask cluster.

Both answer `submit(fn, payload) -> concurrent.futures.Future`, so the job runner and
`POST /api/plan` do not care which one is behind. Runs never execute in the server's
own process (apart from Dask's in-process test clusters), so a running job never stops
the API from answering.
"""

from __future__ import annotations

import concurrent.futures as cf
import time
from collections.abc import Callable
from typing import Any, Protocol

from planner.sim.lifeline import watch_parent
from planner.sim.run import WorkerPool
from server.settings import Settings


class Executor(Protocol):
    kind: str

    def capacity(self) -> int: ...

    def submit(self, fn: Callable[[Any], Any], payload: Any) -> cf.Future: ...

    def abort(self, futures: list[cf.Future]) -> bool:
        """Stop these runs at once; True if other in-flight runs were stopped too."""
        ...

    def describe(self) -> dict[str, Any]: ...

    def close(self) -> None: ...


class LocalPool:
    """`workers` spawned processes: the library's pool (planner/sim/run.py `WorkerPool`, the
    one `compare` and `sweep` use) behind the executor interface."""

    kind = "local"

    def __init__(self, workers: int):
        self.workers = workers
        self._pool = WorkerPool(workers, initializer=watch_parent)

    def capacity(self) -> int:
        return self.workers

    def submit(self, fn, payload) -> cf.Future:
        return self._pool.submit(fn, payload)

    def abort(self, futures) -> bool:
        """A process cannot be told to stop one call: kill the pool and start a new one."""
        self._pool.abort()
        return True

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "workers": self.workers}

    def pids(self) -> list[int]:
        return self._pool.pids()

    def close(self) -> None:
        self._pool.close()


class DaskCluster:
    """Runs on a Dask distributed cluster (`AUV_DASK_SCHEDULER=tcp://host:8786`)."""

    kind = "dask"

    def __init__(self, address: str):
        from distributed import Client

        self.address = address
        self.client = Client(address, timeout="10s", set_as_default=False)
        self._slots = (0.0, 1)

    def capacity(self) -> int:
        at, n = self._slots
        if time.monotonic() - at > 5.0:  # workers may join or leave
            try:
                n = max(1, sum(self.client.nthreads().values()))
            except Exception:  # scheduler unreachable: keep dispatching one at a time
                n = max(1, n)
            self._slots = (time.monotonic(), n)
        return n

    def submit(self, fn, payload) -> cf.Future:
        out: cf.Future = cf.Future()
        out.set_running_or_notify_cancel()
        fut = self.client.submit(fn, payload, pure=False)
        out.dask_future = fut  # type: ignore[attr-defined]

        def done(f) -> None:
            try:
                out.set_result(f.result())
            except BaseException as exc:  # noqa: BLE001 (cancelled, lost worker, ...)
                if not out.done():
                    out.set_exception(exc)

        fut.add_done_callback(done)
        return out

    def abort(self, futures) -> bool:
        for f in futures:
            d = getattr(f, "dask_future", None)
            if d is not None:
                d.cancel()
        return False

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "scheduler": self.address, "workers": self.capacity()}

    def close(self) -> None:
        self.client.close()


def make_executor(settings: Settings) -> Executor:
    if settings.dask_scheduler:
        return DaskCluster(settings.dask_scheduler)
    return LocalPool(settings.workers)
