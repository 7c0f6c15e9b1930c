"""The job runner: one thread that feeds queued runs from the store to the executor.

It keeps at most `executor.capacity()` runs in flight (so `POST /api/plan` waits for
one run at most, and a cancelled job has little left to finish), writes each result as
soon as it arrives, fails runs that exceed `run_timeout_s`, and puts back the runs of a
worker that died. A result the store cannot take now (its file locked from outside for
longer than the store's retries) is kept and written again on the next turn, never
dropped.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from server.jobs.execution import Executor
from server.jobs.store import Store, StoreBusy
from server.jobs.worker import execute_run
from server.settings import Settings

log = logging.getLogger("server")

Key = tuple[str, int]


@dataclass
class InFlight:
    future: cf.Future
    started: float


class JobRunner:
    def __init__(self, store: Store, executor: Executor, settings: Settings):
        self.store = store
        self.executor = executor
        self.settings = settings
        self._inflight: dict[Key, InFlight] = {}
        self._done: queue.SimpleQueue[Key] = queue.SimpleQueue()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._collateral: set[Key] = set()  # stopped because another run had to be killed
        self._aborts: queue.SimpleQueue[cf.Future] = queue.SimpleQueue()  # from other threads
        self._unsaved: list[tuple[Key, Callable[[], None]]] = []  # writes to do again
        self._thread = threading.Thread(target=self._loop, name="job-runner", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def abort(self, future: cf.Future) -> None:
        """Stop a run submitted outside the job queue (a timed-out POST /api/plan): done on
        the runner's thread, so job runs stopped with it are requeued as collateral."""
        self._aborts.put(future)
        self._wake.set()

    def _abort_foreign(self) -> None:
        futures = []
        while True:
            try:
                futures.append(self._aborts.get_nowait())
            except queue.Empty:
                break
        if futures and self.executor.abort(futures):
            self._collateral.update(self._inflight)

    @property
    def in_flight(self) -> int:
        return len(self._inflight) + len(self._unsaved)

    def _save(self, key: Key, result: dict) -> None:
        self._write(key, lambda: self.store.finish_run(key[0], key[1], result))

    def _write(self, key: Key, fn: Callable[[], None], retry: bool = False) -> None:
        try:
            fn()
        except Exception as exc:
            if not retry:  # said once; a store that stays unwritable is in /api/health
                log.warning("cannot record run %s yet (%s); keeping it to write again",
                            key, exc)
            self._unsaved.append((key, fn))

    def _flush_unsaved(self) -> None:
        pending, self._unsaved = self._unsaved, []
        for key, fn in pending:
            self._write(key, fn, retry=True)

    def stop(self) -> None:
        """Stop dispatching; runs in flight go back to the queue for the next start."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=30)
        self._flush_unsaved()
        for (job_id, idx) in list(self._inflight):
            self.store.requeue_run(job_id, idx, "the server was stopped while this run was "
                                   "running", count_attempt=False,
                                   max_attempts=self.settings.max_run_attempts)
        self._inflight.clear()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._flush_unsaved()
                self._collect()
                self._abort_foreign()
                self._check_timeouts()
                self._dispatch()
            except StoreBusy as exc:  # locked from outside: said in a line, tried again
                log.warning("job runner: %s; trying again", exc)
                time.sleep(1.0)
            except Exception:  # keep serving: a store hiccup must not end the runner
                log.exception("job runner iteration failed")
                time.sleep(1.0)
            self._wake.wait(timeout=0.5)
            self._wake.clear()

    def _dispatch(self) -> None:
        free = self.executor.capacity() - len(self._inflight)
        for job_id, idx, payload in self.store.claim_runs(free):
            key = (job_id, idx)
            if "error" in payload:  # its stored scenario is damaged: nothing to run
                self._save(key, {"error": payload["error"]})
                continue
            try:
                fut = self.executor.submit(execute_run, payload)
            except Exception as exc:
                log.exception("cannot submit run %s", key)
                self._inflight[key] = InFlight(cf.Future(), time.monotonic())
                self._inflight[key].future.set_exception(exc)
                self._done.put(key)
                continue
            self._inflight[key] = InFlight(fut, time.monotonic())
            fut.add_done_callback(lambda _f, k=key: (self._done.put(k), self._wake.set()))

    def _collect(self) -> None:
        while True:
            try:
                key = self._done.get_nowait()
            except queue.Empty:
                return
            item = self._inflight.pop(key, None)
            if item is None:
                continue
            job_id, idx = key
            collateral = key in self._collateral
            self._collateral.discard(key)
            try:
                result = item.future.result()
            except (cf.process.BrokenProcessPool, cf.CancelledError) as exc:
                note = ("stopped because the worker pool was restarted" if collateral else
                        f"its worker died ({type(exc).__name__})")
                self._write(key, lambda k=key, n=note, c=not collateral: self.store.requeue_run(
                    k[0], k[1], n, count_attempt=c, max_attempts=self.settings.max_run_attempts))
                continue
            except Exception as exc:  # e.g. a Dask worker lost: a failed attempt
                note = f"{type(exc).__name__}: {exc}"[:500]
                self._write(key, lambda k=key, n=note: self.store.requeue_run(
                    k[0], k[1], n, count_attempt=True,
                    max_attempts=self.settings.max_run_attempts))
                continue
            self._save(key, result)

    def _check_timeouts(self) -> None:
        limit = self.settings.run_timeout_s
        now = time.monotonic()
        late = [k for k, v in self._inflight.items() if now - v.started > limit]
        if not late:
            return
        futures = []
        for job_id, idx in late:
            futures.append(self._inflight.pop((job_id, idx)).future)
            self._save((job_id, idx), {"error": f"timed out: the run took longer than "
                                       f"run_timeout_s={limit:g} s"})
        if self.executor.abort(futures):
            self._collateral.update(self._inflight)
