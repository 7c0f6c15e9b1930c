"""Where runs execute: a bounded local pool of worker processes, or a Dask cluster.

Both answer `submit(fn, payload) -> concurrent.futures.Future`, so the job runner and
`POST /api/plan` do not care which one is behind. Runs never execute in the server's
own process (apart from Dask's in-process test clusters), so a running job never stops
the API from answering.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing as mp
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from server.settings import Settings
from server.worker import init_worker

log = logging.getLogger("server")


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
    """`workers` processes (spawned, so no state leaks in from the server)."""

    kind = "local"

    def __init__(self, workers: int):
        self.workers = workers
        self._lock = threading.Lock()
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=self.workers,
                                      mp_context=mp.get_context("spawn"),
                                      initializer=init_worker)

    def capacity(self) -> int:
        return self.workers

    def submit(self, fn, payload) -> cf.Future:
        with self._lock:
            try:
                return self._pool.submit(fn, payload)
            except cf.process.BrokenProcessPool:
                log.warning("worker pool was broken (a worker died); starting a new one")
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                return self._pool.submit(fn, payload)

    def abort(self, futures) -> bool:
        """A process cannot be told to stop one call: kill the pool and start a new one."""
        with self._lock:
            old = self._pool
            procs = list(getattr(old, "_processes", {}).values())
            for p in procs:
                p.kill()
            old.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
        return True

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "workers": self.workers}

    def pids(self) -> list[int]:
        return [p.pid for p in getattr(self._pool, "_processes", {}).values()]

    def close(self) -> None:
        with self._lock:
            procs = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.kill()
            for p in procs:
                p.join(timeout=5)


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
